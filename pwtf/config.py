"""One source of parameters: Hydra composition over ``conf/`` with structured configs.

``compose(scene, profile, overrides)`` is the only place configs are built. Both entry points use
it: ``dvc repro`` (through the per-scene ``config`` stage, which writes one resolved file per
stage holding only the keys that stage reads) and Hydra sweeps (``stages/plan.py --multirun``).
DVC therefore hashes exactly what each stage reads, after interpolation, and re-runs exactly
the stages whose inputs changed.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from omegaconf import MISSING, DictConfig, OmegaConf

from pwtf.io import StageError, write_text


def project_root() -> Path:
    """The project a command works on: $PWTF_ROOT, else the current folder if it holds conf/
    (DVC runs stages from the folder of dvc.yaml), else the checkout pwtf was installed from."""
    env = os.environ.get("PWTF_ROOT")
    if env:
        return Path(env).resolve()
    cwd = Path.cwd()
    if (cwd / "conf" / "config.yaml").is_file():
        return cwd
    return Path(__file__).resolve().parents[1]


REPO = project_root()
CONF_DIR = REPO / "conf"
PIPELINE_FILE = REPO / "pipeline.yaml"


# ----------------------------------------------------------------------------- structured configs


@dataclass
class BoardConfig:
    inner_cols: int = 7
    """Inner corners along the board's x axis (one count even, the other odd)."""
    inner_rows: int = 6
    """Inner corners along the board's y axis."""
    square_m: float = 0.04
    """Square side in metres (the paper's board: 7x10 inner corners of 11.15 mm; synthetic scans
    use 4 cm so OpenCV finds the board at 320x240)."""


@dataclass
class CaptureConfig:
    video: str = ""
    """A user's own capture: path to a video file (relative to the repo) ..."""
    images: str = ""
    """... or to a folder of images."""
    robot_base: list[float] = field(default_factory=lambda: [-0.45, 0.0, 0.0])
    """Robot base position in the table frame (metres) for a user capture."""


@dataclass
class SceneConfig:
    name: str = MISSING
    """Scene id; conf/scene/<name>.yaml."""
    kind: str = "synthetic"
    """'synthetic' (a pybullet world made by the scan stage) or 'capture' (a user's video)."""
    task: str = ""
    """Task name in the registry (synthetic scenes; optional for captures)."""
    seed: int = 0
    """Layout seed of a synthetic scene (the paper uses five layouts per task)."""
    distractors: int = 0
    """Number of distractor objects added to a synthetic layout."""
    instruction: str = ""
    """Free-form instruction; empty means the task's own instruction."""
    board: BoardConfig = field(default_factory=BoardConfig)
    capture: CaptureConfig = field(default_factory=CaptureConfig)


@dataclass
class ResolutionConfig:
    width: int = 640
    """Scan image width (px); stages that render at scan resolution interpolate this."""
    height: int = 480
    """Scan image height (px)."""


def _scan_default():
    from pwtf.synth.scan import ScanConfig

    return ScanConfig()


def _poses_default():
    from pwtf.poses.export import PosesConfig

    return PosesConfig()


def _splat_default():
    from pwtf.splat.stage import SplatStageConfig

    return SplatStageConfig()


def _mesh_default():
    from pwtf.mesh.tsdf import MeshConfig

    return MeshConfig()


def _gt_twin_default():
    from pwtf.twin.export_gt import GtTwinConfig

    return GtTwinConfig()


def _segment_default():
    from pwtf.segment.config import SegmentConfig

    return SegmentConfig()


def _reconstruct_default():
    from pwtf.twin.reconstruct import TwinBuildConfig

    return TwinBuildConfig()


@dataclass
class TwinStageConfig:
    gt: Any = field(default_factory=_gt_twin_default)
    """pwtf.twin.export_gt.GtTwinConfig: the twin exported from ground truth (upper bound)."""
    build: Any = field(default_factory=_reconstruct_default)
    """pwtf.twin.reconstruct.TwinBuildConfig: the reconstructed twin (solids, hulls, physics
    guesses, Gaussian anchoring) built from the segment stage's output."""


def _mpc_default():
    from pwtf.plan.mpc import MpcConfig

    return MpcConfig()


def _critic_default():
    from pwtf.vlm import CriticConfig

    return CriticConfig(backend="oracle")


@dataclass
class PlanStageConfig:
    method: str = "full"
    """Name of the method (a folder under data/episodes/<scene>/): full, wo_views, wo_subtasks, ..."""
    twin: str = "reconstruction"
    """Which twin to plan in: 'reconstruction' (data/twin, built from the scan) or 'ground_truth'
    (data/twin_gt, the reconstruction upper bound)."""
    critic: Any = field(default_factory=_critic_default)
    """pwtf.vlm.CriticConfig: oracle, random or openai (+ response cache)."""
    mpc: Any = field(default_factory=_mpc_default)
    """pwtf.plan.mpc.MpcConfig: step budget, CEM, action execution, workers."""


@dataclass
class PwtfConfig:
    scene: SceneConfig = field(default_factory=SceneConfig)
    profile: str = "default"
    """Name of the profile that was applied (ci, default, gpu)."""
    resolution: ResolutionConfig = field(default_factory=ResolutionConfig)
    scan: Any = field(default_factory=_scan_default)
    """pwtf.synth.scan.ScanConfig: how a synthetic scene's handheld scan is filmed."""
    poses: Any = field(default_factory=_poses_default)
    """pwtf.poses.export.PosesConfig: keyframes, SfM, chessboard alignment."""
    splat: Any = field(default_factory=_splat_default)
    """pwtf.splat.stage.SplatStageConfig: the 2DGS fit and its evaluation."""
    mesh: Any = field(default_factory=_mesh_default)
    """pwtf.mesh.tsdf.MeshConfig: TSDF fusion of rendered median depth, workspace crop."""
    segment: Any = field(default_factory=_segment_default)
    """pwtf.segment.config.SegmentConfig: names, proposals, voting, naming critic / clicks."""
    twin: TwinStageConfig = field(default_factory=TwinStageConfig)
    plan: PlanStageConfig = field(default_factory=PlanStageConfig)
    score: dict[str, Any] = field(default_factory=dict)
    """pwtf.score.execute.ScoreConfig keys (checked by the score stage), plus ``method``."""


STAGE_KEYS: dict[str, tuple[str, ...]] = {
    "scan": ("scene.name", "scene.kind", "scene.task", "scene.seed", "scene.distractors",
             "scene.instruction", "scene.board", "scene.capture", "scan"),
    "poses": ("scene.name", "poses"),
    "splat": ("scene.name", "splat"),
    "mesh": ("scene.name", "mesh"),
    "segment": ("scene.name", "segment"),
    "twin": ("scene.name", "segment", "twin.build"),
    "twin_metrics": ("scene.name",),
    "twin_gt": ("scene.name", "twin.gt"),
    "plan": ("scene.name", "scene.task", "scene.instruction", "plan"),
    "score": ("scene.name", "score"),
}
"""The keys each stage reads. The config stage writes exactly these to data/config/<scene>/<stage>.yaml,
which is what DVC hashes for that stage, and the stage reads nothing else."""


def as_dataclass(cls, node):
    """A validated dataclass instance of ``cls`` from a (plain or structured) config node."""
    return OmegaConf.to_object(OmegaConf.merge(_unfrozen(OmegaConf.structured(cls)), node))


def _unfrozen(node):
    """Frozen dataclasses (the stage libraries' presets) become read-only nodes; overrides must
    still apply, so drop the flag everywhere while keeping the types."""
    OmegaConf.set_readonly(node, False)
    for key in node.keys() if isinstance(node, DictConfig) else []:
        child = node._get_node(key)
        if isinstance(child, DictConfig):
            _unfrozen(child)
    return node


def schema_node() -> DictConfig:
    return _unfrozen(OmegaConf.structured(PwtfConfig))


def _register() -> None:
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(name="pwtf_schema", node=schema_node())


# ----------------------------------------------------------------------------- composition


PIPELINE_TWINS = {"twin": "reconstruction", "twin_gt": "ground_truth"}
"""pipeline.yaml's ``twin`` (the folder dvc.yaml makes plan and score depend on) -> plan.twin."""


def read_pipeline(path: Path = PIPELINE_FILE) -> dict:
    """pipeline.yaml: which scenes and which profile a plain ``dvc repro`` runs."""
    if not path.is_file():
        raise StageError("config", "pipeline.yaml is missing", path, "restore it from git")
    data = OmegaConf.to_container(OmegaConf.load(path), resolve=True)
    for key in ("profile", "scenes"):
        if key not in data:
            raise StageError("config", f"pipeline.yaml has no '{key}'", path)
    data.setdefault("overrides", [])
    data.setdefault("twin", "twin")
    if data["twin"] not in PIPELINE_TWINS:
        raise StageError("config", f"pipeline.yaml: twin must be one of {sorted(PIPELINE_TWINS)}, got {data['twin']!r}",
                         path, "twin: twin (reconstructed) or twin: twin_gt (ground truth, the upper bound)")
    return data


def available(group: str, conf_dir: Path = CONF_DIR) -> list[str]:
    return sorted(p.stem for p in (conf_dir / group).glob("*.yaml"))


def compose(scene: str, profile: str | None = None, overrides: list[str] | tuple[str, ...] = (),
            conf_dir: Path = CONF_DIR) -> DictConfig:
    """Compose the full, validated config of one scene. Errors name the key or file at fault."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    _register()
    for group, name in (("scene", scene), ("profile", profile)):
        if name is not None and name not in available(group, conf_dir):
            raise StageError("config", f"unknown {group} '{name}' (known: {', '.join(available(group, conf_dir))})",
                             conf_dir / group, f"add conf/{group}/{name}.yaml or pick a known one")
    args = [f"scene={scene}"] + ([f"profile={profile}"] if profile else []) + list(overrides)
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(conf_dir), version_base="1.3"):
            cfg = hydra_compose(config_name="config", overrides=args)
        # Re-check against the schema: `+key=...` appends bypass Hydra's own struct check.
        cfg = OmegaConf.merge(schema_node(), OmegaConf.to_container(cfg))
        OmegaConf.resolve(cfg)
    except (HydraException, OmegaConfBaseException) as exc:
        raise StageError("config", f"bad configuration: {exc}", conf_dir,
                         "check the key names and types against pwtf/config.py") from exc
    finally:
        GlobalHydra.instance().clear()
    if cfg.scene.name != scene:
        raise StageError("config", f"conf/scene/{scene}.yaml sets scene.name={cfg.scene.name!r}",
                         conf_dir / "scene" / f"{scene}.yaml", f"set scene.name: {scene}")
    if cfg.scene.seed < 0:
        raise StageError("config", f"scene.seed must be >= 0, got {cfg.scene.seed}",
                         conf_dir / "scene" / f"{scene}.yaml")
    return cfg


def _select(cfg: DictConfig, keys: tuple[str, ...]) -> dict:
    out: dict = {}
    for dotted in keys:
        value = OmegaConf.select(cfg, dotted, throw_on_missing=True)
        node = out
        *parents, leaf = dotted.split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = OmegaConf.to_container(value, resolve=True) if isinstance(value, DictConfig) else value
    return out


def stage_params(cfg: DictConfig, stage: str) -> dict:
    """The resolved keys that ``stage`` reads (see STAGE_KEYS)."""
    return _select(cfg, STAGE_KEYS[stage])


def write_stage_configs(scene: str, out_dir: Path, pipeline: dict | None = None) -> list[Path]:
    """The config stage: compose once, write one resolved YAML per stage (atomically)."""
    pipeline = pipeline or read_pipeline()
    # pipeline.yaml's twin decides plan.twin, so the twin DVC tracks is the twin plan reads.
    twin = PIPELINE_TWINS[pipeline.get("twin", "twin")]
    cfg = compose(scene, pipeline["profile"], [*pipeline["overrides"], f"plan.twin={twin}"])
    paths = []
    for stage in STAGE_KEYS:
        text = OmegaConf.to_yaml(OmegaConf.create(stage_params(cfg, stage)), sort_keys=True)
        paths.append(write_text(Path(out_dir) / f"{stage}.yaml", text, stage="config"))
    return paths


def load_stage_config(path: str | Path, stage: str) -> DictConfig:
    """Read a stage's resolved config, re-validated against the structured schema."""
    path = Path(path)
    if not path.is_file():
        raise StageError(stage, "stage config is missing", path,
                         "run `dvc repro config@<scene>` (or `python stages/config.py <scene>`)")
    data = OmegaConf.load(path)
    schema = schema_node()
    try:
        merged = OmegaConf.merge(schema, data)
    except Exception as exc:  # noqa: BLE001 - OmegaConf raises several types; all mean the same
        raise StageError(stage, f"invalid stage config: {exc}", path) from exc
    # Only the declared keys: reading an undeclared one is an error, not a silent default.
    cfg = OmegaConf.create(_select(merged, STAGE_KEYS[stage]))
    OmegaConf.set_struct(cfg, True)
    return cfg
