"""Execute a planned episode in the ground-truth world (the stand-in for the real arm) and judge it.

What the real system does (paper, supplementary): the joint trajectory planned in the twin is sent
to the arm as joint-angle commands, and grasps close until a force threshold. Here:

* the ground-truth world (world.json: the true masses, frictions, damping, which the twin never
  saw) is rebuilt with the Franka at the **twin's** base pose and settled like the twin is;
* every row of ``trajectory.json`` (240 Hz: 7 arm joint targets + 2 finger targets) becomes a
  position-control target; fingers that close are force-capped at :attr:`ScoreConfig.grasp_force`:
  they stop once their contact force reaches it and then hold the object with that force (by
  default the force the planner's rollouts close with, read from episode.json, so the twin and the
  ground truth squeeze alike);
* break-away joints (a plug in its socket) are watched: the plan step and simulation step at which
  each one broke are recorded in both worlds (``broken``, ``twin_broken``);
* after each plan step the task's criterion and progress are evaluated on the true state, and
  irreversible results are looked for (an object off the table or below its top).

The twin side: the planner's saved twin states (``states/state_<k+1>.json``; ``.bullet.gz`` in
older episodes) are restored into the twin from twin.json (or, when absent, the trajectory is
replayed in the twin), so the twin's verdict and its predicted images come from the same states
the planner saw.

Future fidelity: after every step both worlds are rendered from the step's chosen view
(TinyRenderer, :mod:`pwtf.score.fidelity`) and compared (PSNR, per-object mask IoU).

Every input problem that makes the trial meaningless (missing or malformed files, an episode of
another scene, a trajectory whose rows do not fit the robot) is a :class:`pwtf.io.StageError`;
everything that went wrong *during* the trial (out-of-limits joints, objects knocked off, the
criterion never met) is a recorded failure with its reason.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import pybullet as p

from pwtf import schemas
from pwtf.io import StageError, read_json
from pwtf.schemas import Episode, Twin, World
from pwtf.score.fidelity import mean_or_none, object_ious, psnr, render_rgb_seg
from pwtf.sim.pool import episode_state_file, restore_state_file, state_file_exists

if TYPE_CHECKING:
    from pwtf.plan.mpc import ObjectAxis

STAGE = "score"
N_ARM = 7
N_COLUMNS = 9
"""7 arm joints + 2 finger joints per trajectory row."""


@dataclass
class ScoreConfig:
    """How an episode is executed and judged in the ground-truth world."""

    scene: str = ""
    """Expected scene name; when set, the episode's and the twin's scene must equal it."""
    twin: str = "ground_truth"
    """Which twin the episode was planned in, as plan.twin: 'ground_truth' (data/twin_gt/<scene>) or
    'reconstruction' (data/twin/<scene>); used when neither twin_json nor episode_dir/twin.json is."""
    twin_json: str = ""
    """Explicit twin.json the episode was planned in ('' = see ``twin``)."""
    data_root: str = ""
    """The pipeline's data/ folder (twins, stage metrics for the report); '' = found from the episode
    folder's place (data/episodes/<scene>/<method>/)."""
    method: str = ""
    """Method name recorded in metrics.json ('' = the episode folder's name under
    data/episodes/<scene>/, else episode.json's method)."""
    position_gain: float | None = None
    """Arm position-control gain; None: the planner's (episode.json's ``config.action.position_gain``,
    else :attr:`pwtf.sim.actions.ActionConfig.position_gain`), so the arm tracks as in the twin."""
    grasp_force: float | None = None
    """The gripper's grasp force (N): closing fingers are driven closed with their motor force capped
    at it, so they stop once the contact force reaches it and keep squeezing with it, as the Franka
    Hand's force-controlled grasp does. None: the force the planner's rollouts close with
    (episode.json's ``config.action.finger_force``, else
    :attr:`pwtf.sim.actions.ActionConfig.finger_force`): the twin and the replay then apply one
    gripper law with one force, and a grasp that held in the twin is executed the same way (issue
    8: closing at 40 N and then holding at 20 N squeezed half as hard as the twin did)."""
    finger_force: float | None = None
    """Finger motor force (N) while the fingers open (and for the twin replay); None: as
    ``grasp_force``'s default."""
    grasp_detect: float = 0.75
    """A grasp is recorded (``grasps``) once both fingers press with this fraction of the grasp force."""
    grasp_squeeze_m: float = 0.001
    """How far the fingers must be commanded open beyond their width at a recorded grasp before it
    counts as released."""
    settle_steps: int = 0
    """Extra simulation steps holding the last targets after the trajectory ends."""
    success_when: Literal["any_step", "final"] = "any_step"
    """'any_step': success when the criterion held after some plan step (the planner stops at the
    first one); 'final': only the state after the whole trajectory counts."""
    fall_margin_m: float = 0.03
    """An object whose base frame is this far below the table top, or beyond the table's edge, is
    off the table: an irreversible result, hence a failure."""
    limit_tolerance_rad: float = 1e-3
    """Joint targets may exceed the URDF limits by this much before the trajectory is refused."""
    joint_speed: Literal["time_scale", "refuse", "off"] = "time_scale"
    """The Franka's joint velocity limits (2.175 rad/s for joints 1-4, 2.61 rad/s for 5-7, read from
    the URDF) applied to the commanded trajectory: 'time_scale' (default) inserts interpolated rows
    wherever consecutive targets (the first one against the arm's settled start) would move a joint
    faster, so the path is unchanged and only slower, as a real arm's trajectory generator does;
    'refuse' rejects such a trajectory as a failure (reason ``joint_speed_limit: ...``), as the arm's
    reflex would stop it; 'off' replays it as planned."""
    joint_speed_fraction: float = 1.0
    """Fraction of the URDF velocity limits the commanded trajectory may use."""
    pose_tolerance_m: float = 0.05
    """The last resort of the scene check (:func:`identify_scene`), when neither the episode's
    provenance nor a scene.json beside world.json names the scene: at least half of the twin's
    objects must lie within this (table plane) of world.json's (else another scene)."""
    gt_twin_tolerance_m: float = 0.002
    """A ground-truth twin (exported from world.json) must have every object within this of its
    world.json position (else it is stale, exported from an older world)."""
    gt_twin_tolerance_rad: float = 0.02
    """... and within this of its world.json orientation."""
    twin_source: Literal["auto", "states", "replay"] = "auto"
    """Where the twin's states after each step come from: the planner's saved states, a replay of
    the trajectory in the twin, or 'auto' (states when all are present)."""
    fidelity: bool = True
    """Render both worlds after each step and compare them."""
    fidelity_size: int = 128
    """Width and height of the fidelity renders, pixels."""
    show_arm: bool = False
    """Draw the whole arm in renders (default: gripper only, like the planner's futures; 4x faster)."""
    moved_tolerance_m: float = 0.005
    """An object counts as moved (for the mask IoU) when its base moved more than this or a joint
    of it moved more than this (m or rad) in either world."""
    video: bool = True
    """Record the ground-truth execution as video frames (for the report)."""
    video_every: int = 8
    """Control rows between video frames (8 at 240 Hz = 30 frames/s)."""
    video_size: int = 160
    """Video frame size, pixels."""
    video_show_arm: bool = True
    """Draw the whole arm in the video (about 3x slower per frame than the gripper alone)."""
    video_view: str = ""
    """Twin view the video is filmed from ('' = the first step's view, else 'front')."""
    preview_size: int = 256
    """Size of the start-state renders of both worlds shown in the report (0 = none)."""

    @classmethod
    def from_dict(cls, data) -> ScoreConfig:
        """From a plain mapping (the stage's resolved config); unknown keys are errors."""
        import dataclasses

        data = dict(data or {})
        unknown = sorted(set(data) - {f.name for f in dataclasses.fields(cls)})
        if unknown:
            raise StageError(
                STAGE,
                f"unknown score config keys {unknown}",
                None,
                "remove them from conf/ (see pwtf/score/execute.py ScoreConfig)",
            )
        out = cls(**data)
        if out.joint_speed not in ("time_scale", "refuse", "off"):
            raise StageError(
                STAGE,
                f"score.joint_speed must be 'time_scale', 'refuse' or 'off', got {out.joint_speed!r}",
                None,
                "fix score.joint_speed in conf/",
            )
        return out


@dataclass
class StepRecord:
    """One executed plan step, in both worlds."""

    step: int
    subtask: str
    view: str
    rows: int
    success: bool
    progress: float
    twin_success: bool | None = None
    twin_progress: float | None = None
    episode_success_in_twin: bool = False
    psnr: float | None = None
    iou: dict[str, float | None] = field(default_factory=dict)
    iou_mean: float | None = None
    irreversible: list[str] = field(default_factory=list)
    broken: list[str] = field(default_factory=list)
    """Break-away joints ('child/name', ground-truth names) broken in the ground-truth world after
    this step."""
    twin_broken: list[str] = field(default_factory=list)
    """The same in the twin."""


@dataclass
class ScoreResult:
    """The outcome of one trial in the ground-truth world."""

    scene: str
    task: str
    method: str
    critic: str
    seed: int
    instruction: str
    success: bool
    reason: str
    """Empty on success; else why it failed (irreversible result, refused trajectory, criterion not met)."""
    final_progress: float
    success_step: int | None
    """Plan step after which the criterion first held in the ground-truth world (None: never)."""
    twin_success: bool
    twin_final_progress: float | None
    twin_source: str
    episode_success_in_twin: bool
    critic_verdict: bool | None
    steps: list[StepRecord] = field(default_factory=list)
    rows_total: int = 0
    rows_executed: int = 0
    irreversible: list[str] = field(default_factory=list)
    grasps: list[dict] = field(default_factory=list)
    gripper: dict[str, float] = field(default_factory=dict)
    """The gripper law's forces (N) and the arm's gain the replay used."""
    broken: dict[str, dict] = field(default_factory=dict)
    """Break-away joints that broke in the ground-truth world: 'child/name' -> {'step': plan step,
    'sim_step': simulation steps since the execution started, 'time_s'}."""
    twin_broken: dict[str, dict] = field(default_factory=dict)
    """The same in the twin ({'step'} only when its saved states are used)."""
    max_joint_speed: float = 0.0
    """Largest arm joint speed the trajectory commands, rad/s."""
    joint_speed: dict[str, Any] = field(default_factory=dict)
    """How the joint velocity limits were applied: mode, limits, commanded speed before and after
    time scaling (as a fraction of the limit), rows inserted, the largest speed measured in the
    simulated execution."""
    timings_s: dict[str, float] = field(default_factory=dict)
    images: list[dict[str, np.ndarray]] = field(default_factory=list, repr=False)
    """Per executed step: {'twin': RGB, 'world': RGB} fidelity renders (not saved in metrics)."""
    frames: list[np.ndarray] = field(default_factory=list, repr=False)
    """Video frames of the ground-truth execution."""
    video_view: str = ""
    scene_check: str = ""
    """How world.json was identified as the episode's scene: 'provenance', 'scene.json' or
    'positions' (:func:`identify_scene`)."""
    previews: dict[str, np.ndarray] = field(default_factory=dict, repr=False)
    """Start state of 'twin' and 'world' from the video view (for the report)."""

    @property
    def psnr_mean(self) -> float | None:
        return mean_or_none(s.psnr for s in self.steps)

    @property
    def iou_mean(self) -> float | None:
        return mean_or_none(s.iou_mean for s in self.steps)

    def metrics(self) -> dict[str, Any]:
        """metrics.json content (passes ``schemas.check_metrics('score', ...)``)."""
        import dataclasses

        return {
            "success": self.success,
            "final_progress": self.final_progress,
            "twin_success": self.twin_success,
            "reason": self.reason,
            "success_step": self.success_step,
            "twin_final_progress": self.twin_final_progress,
            "twin_source": self.twin_source,
            "episode_success_in_twin": self.episode_success_in_twin,
            "critic_verdict": self.critic_verdict,
            "scene": self.scene,
            "task": self.task,
            "method": self.method,
            "critic": self.critic,
            "seed": self.seed,
            "instruction": self.instruction,
            "steps_executed": len(self.steps),
            "rows_total": self.rows_total,
            "rows_executed": self.rows_executed,
            "irreversible": list(self.irreversible),
            "grasps": list(self.grasps),
            "gripper": dict(self.gripper),
            "broken": dict(self.broken),
            "twin_broken": dict(self.twin_broken),
            "max_joint_speed": self.max_joint_speed,
            "joint_speed": dict(self.joint_speed),
            "fidelity": {
                "psnr_mean": self.psnr_mean,
                "iou_mean": self.iou_mean,
                "per_step": [dataclasses.asdict(s) for s in self.steps],
            },
            "scene_check": self.scene_check,
            "timings_s": dict(self.timings_s),
        }


# ----------------------------------------------------------------------------- inputs


@dataclass
class Inputs:
    world_json: Path
    world: World
    episode_dir: Path
    episode: Episode
    twin_json: Path
    twin: Twin
    targets: np.ndarray
    """(rows, 9) joint + finger targets."""
    plan_step: np.ndarray
    """(rows,) plan step of each row."""
    dt: float
    names: dict[str, str]
    """Twin object name -> ground-truth name."""
    axes: dict[str, ObjectAxis] = field(default_factory=dict)
    """Reconstructed twin object -> its long-axis frame (:func:`pwtf.plan.mpc.object_axes`), so the twin's
    progress and success are judged as the planner judged them."""
    scene_check: str = ""
    """How world.json was identified as the episode's scene (:func:`identify_scene`)."""


def data_layout(episode_dir) -> tuple[Path | None, str, str]:
    """(data root, scene, method) from the pipeline's episode folders: data/episodes/<scene>/<method>/
    or data/plan/<scene>/; (None, '', '') for any other folder."""
    ep = Path(episode_dir).resolve()
    if ep.parent.parent.name == "episodes":
        return ep.parent.parent.parent, ep.parent.name, ep.name
    if ep.parent.name in ("plan", "episodes"):
        return ep.parent.parent, ep.name, ""
    return None, "", ""


TWIN_FOLDERS = {"ground_truth": "twin_gt", "reconstruction": "twin"}


def _twin_path(episode_dir: Path, scene: str, cfg: ScoreConfig) -> Path:
    if cfg.twin_json:
        return Path(cfg.twin_json)
    local = episode_dir / "twin.json"
    if local.is_file():
        return local
    if cfg.twin not in TWIN_FOLDERS:
        raise StageError(STAGE, f"score.twin must be one of {sorted(TWIN_FOLDERS)}, got {cfg.twin!r}")
    root = Path(cfg.data_root) if cfg.data_root else data_layout(episode_dir)[0]
    if root is None:
        return local
    return root / TWIN_FOLDERS[cfg.twin] / scene / "twin.json"


def load_inputs(world_json, episode_dir, cfg: ScoreConfig) -> Inputs:
    """Read and cross-check world.json, the episode folder and the twin; StageError on any mismatch."""
    from pwtf.plan.mpc import object_axes, role_name_map

    world_json, episode_dir = Path(world_json), Path(episode_dir)
    world = schemas.load(world_json, World, stage=STAGE)
    ep_file = episode_dir / "episode.json"
    if not ep_file.is_file():
        raise StageError(
            STAGE,
            "the episode is missing (no episode.json)",
            ep_file,
            "run the plan stage for this scene first (dvc repro plan@<scene>)",
        )
    episode = schemas.load(ep_file, Episode, stage=STAGE)
    if cfg.scene and episode.scene and episode.scene != cfg.scene:
        raise StageError(
            STAGE,
            f"episode is of scene '{episode.scene}', expected '{cfg.scene}'",
            ep_file,
            "score the episode planned for this scene (re-run plan for it)",
        )
    twin_json = _twin_path(episode_dir, episode.scene or cfg.scene, cfg)
    if not twin_json.is_file():
        raise StageError(
            STAGE,
            "the twin the episode was planned in is missing",
            twin_json,
            "run the twin stage, or set score.twin_json",
        )
    twin = schemas.load(twin_json, Twin, stage=STAGE)
    if episode.scene and twin.scene and episode.scene != twin.scene:
        raise StageError(
            STAGE,
            f"episode is of scene '{episode.scene}' but the twin is of '{twin.scene}'",
            ep_file,
            "plan and score with the twin of the same scene",
        )
    if cfg.scene and twin.scene and twin.scene != cfg.scene:
        raise StageError(STAGE, f"twin is of scene '{twin.scene}', expected '{cfg.scene}'", twin_json)
    if episode.instruction and world.instruction and episode.instruction != world.instruction:
        raise StageError(
            STAGE,
            f"world.json is of another scene: its instruction is '{world.instruction}' (task "
            f"'{world.task}'), the episode's is '{episode.instruction}'",
            world_json,
            "pass the ground truth of the scene the episode was planned for",
        )
    _check_planned_twin(episode, twin_json, ep_file)
    names = role_name_map(world, twin)
    scene_check = _check_layout(world, twin, names, cfg, world_json, twin_json, episode)
    targets, plan_step, dt = _read_trajectory(episode_dir / "trajectory.json", episode)
    axes = object_axes(twin, twin_json)
    return Inputs(
        world_json,
        world,
        episode_dir,
        episode,
        twin_json,
        twin,
        targets,
        plan_step,
        dt,
        names,
        axes,
        scene_check,
    )


def _check_planned_twin(episode: Episode, twin_json: Path, ep_file: Path) -> None:
    """An episode that records its twin's hash must be scored with that twin: its saved states and
    its trajectory belong to it."""
    from pwtf.plan.provenance import file_sha256

    want = (episode.provenance.get("twin") or {}).get("sha256")
    if want and file_sha256(twin_json) != want:
        raise StageError(
            STAGE,
            f"the episode was planned in another twin.json (SHA-256 {want[:12]}..., this one "
            f"{file_sha256(twin_json)[:12]}...): the twin was rebuilt after planning",
            ep_file,
            f"re-plan in {twin_json} (dvc repro plan@<scene>), or score with the twin it was planned in",
        )


def identify_scene(
    world_json, world: World, episode: Episode, twin: Twin, names: dict[str, str], cfg: ScoreConfig
) -> str:
    """Make sure world.json is the ground truth of the scene the episode was planned in; return how
    that was established, or raise a StageError saying why it is another scene's.

    In order: (1) the episode's provenance (:mod:`pwtf.plan.provenance`): a world of another task
    or layout seed is refused; the same SHA-256 identifies it ('provenance'); (2) the scene.json
    whose ground truth world.json is (data/scenes/<S>/gt/world.json) names the scene ('scene.json');
    (3) the last resort, for a world.json passed without either: object positions, at least half of
    the twin's objects within :attr:`ScoreConfig.pose_tolerance_m` of world.json's ('positions'),
    so one badly reconstructed (or settled) object does not read as another scene while a world of
    another layout, where every object moved, does."""
    from pwtf.plan.provenance import file_sha256, scene_manifest_of_world

    scene = episode.scene or twin.scene
    prov = episode.provenance.get("world") or {}
    if prov:
        if (prov.get("task"), prov.get("seed")) != (world.task, world.seed):
            raise StageError(
                STAGE,
                f"world.json is of another scene: it is task '{world.task}' layout seed {world.seed}, "
                f"the episode was planned in '{prov.get('task')}' seed {prov.get('seed')} "
                f"(scene '{episode.provenance.get('scene', scene)}')",
                world_json,
                "pass the ground truth of the scene the episode was planned for",
            )
        if prov.get("sha256") == file_sha256(world_json):
            return "provenance"
    manifest = scene_manifest_of_world(world_json)
    if manifest is not None and scene:
        if manifest.name != scene:
            raise StageError(
                STAGE,
                f"world.json is of another scene: it is the ground truth of '{manifest.name}' "
                f"(its scene.json), the episode and the twin are of '{scene}'",
                world_json,
                f"pass data/scenes/{scene}/{manifest.ground_truth}/world.json",
            )
        return "scene.json"
    return _check_positions(world, twin, names, cfg, world_json)


def _check_positions(world: World, twin: Twin, names: dict[str, str], cfg: ScoreConfig, world_json) -> str:
    from pwtf.twin.export_gt import SCENERY_ROLES

    gt = {o.name: o for o in world.objects}
    offsets = {}
    for t in twin.objects:
        if t.name not in names or t.role in SCENERY_ROLES or names[t.name] not in gt:
            continue
        o = gt[names[t.name]]
        offsets[o.name] = float(np.linalg.norm(np.subtract(t.pose.position[:2], o.pose.position[:2])))
    near = [n for n, d in offsets.items() if d <= cfg.pose_tolerance_m]
    if offsets and 2 * len(near) < len(offsets):
        far = sorted(((d, n) for n, d in offsets.items() if d > cfg.pose_tolerance_m), reverse=True)
        listed = ", ".join(f"'{n}' is {d * 100:.1f} cm" for d, n in far)
        raise StageError(
            STAGE,
            f"world.json is of another scene: {listed} from where the twin has it "
            f"({len(near)} of {len(offsets)} objects within {cfg.pose_tolerance_m * 100:.1f} cm; "
            "neither the episode's provenance nor a scene.json beside world.json names the scene), or "
            "the twin's objects are reconstructed that far off",
            world_json,
            "pass the ground truth of the scene the twin was built from; if it is that scene, "
            "check the objects' centroid errors in twin_metrics (badly segmented objects), re-plan "
            "(episodes now record the world they were planned for) or raise score.pose_tolerance_m",
        )
    return "positions"


def _check_layout(
    world: World,
    twin: Twin,
    names: dict[str, str],
    cfg: ScoreConfig,
    world_json,
    twin_path,
    episode: Episode,
) -> str:
    """The goal's objects must exist in both, world.json must be the episode's scene
    (:func:`identify_scene`, whose answer is returned) and a ground-truth twin must be exported
    from it."""

    gt = {o.name: o for o in world.objects}
    goal_objects = [v for k, v in world.goal.items() if k in ("object", "container") and isinstance(v, str)]
    mapped = set(names.values())
    missing = [n for n in goal_objects if n not in gt or n not in mapped]
    if missing:
        raise StageError(
            STAGE,
            f"the task's objects {missing} are not in both world.json and the twin "
            f"(twin objects: {[o.name for o in twin.objects]})",
            world_json,
            "pass the ground truth of the scene the twin was built from",
        )
    how = identify_scene(world_json, world, episode, twin, names, cfg)
    if twin.source == "ground_truth":
        stale = stale_gt_twin(world, twin, names, cfg.gt_twin_tolerance_m, cfg.gt_twin_tolerance_rad)
        if stale:
            raise StageError(
                STAGE,
                f"the ground-truth twin was not exported from this world.json: {stale}",
                twin_path,
                "re-export it from the current world (dvc repro twin_gt@<scene>, or delete it and let "
                "the suite export one), then re-plan: its episode was planned in a stale twin",
            )
    return how


def stale_gt_twin(world: World, twin: Twin, names: dict[str, str], tol_m: float, tol_rad: float) -> str:
    """'' when every object of a ground-truth twin sits exactly where world.json has it, else the
    worst mismatch. A ground-truth twin is exported from world.json, so any offset means it was
    exported from another (an older) version of the world: planning in it is planning for objects
    that are not there (issue 8: cucumber_basket_s0's twin had the cucumber 3 cm and 72 degrees off
    after the scene was regenerated, and the plan grasped air in the ground-truth world)."""
    from pwtf.twin.export_gt import SCENERY_ROLES

    gt = {o.name: o for o in world.objects}
    worst, out = 0.0, ""
    for t in twin.objects:
        o = gt.get(names.get(t.name, ""))
        if o is None or t.role in SCENERY_ROLES:
            continue
        d = float(np.linalg.norm(np.subtract(t.pose.position, o.pose.position)))
        dot = abs(float(np.dot(t.pose.quaternion, o.pose.quaternion)))
        a = 2.0 * float(np.arccos(min(1.0, dot)))
        score = max(d / tol_m, a / tol_rad)
        if score > 1.0 and score > worst:
            worst = score
            out = (
                f"'{o.name}' is {d * 1000:.1f} mm and {np.degrees(a):.1f} deg from its world.json pose "
                f"(tolerance {tol_m * 1000:.1f} mm, {np.degrees(tol_rad):.1f} deg)"
            )
    return out


def _read_trajectory(path: Path, episode: Episode) -> tuple[np.ndarray, np.ndarray, float]:
    data = read_json(path, STAGE)
    if not isinstance(data, dict) or "targets" not in data:
        raise StageError(STAGE, "trajectory.json has no 'targets'", path, "re-run the plan stage")
    rows = data["targets"]
    cols = data.get("columns")
    if cols is not None and len(cols) != N_COLUMNS:
        raise StageError(
            STAGE,
            f"trajectory does not fit the robot: {len(cols)} columns {cols}, the Franka takes "
            f"{N_COLUMNS} (7 arm joints + 2 fingers)",
            path,
            "plan for the Franka Panda (pwtf.sim.robot)",
        )
    bad = [i for i, r in enumerate(rows) if not isinstance(r, list) or len(r) != N_COLUMNS]
    if bad:
        i = bad[0]
        n = len(rows[i]) if isinstance(rows[i], list) else type(rows[i]).__name__
        raise StageError(
            STAGE,
            f"trajectory does not fit the robot: row {i} has {n} joint values, the Franka takes "
            f"{N_COLUMNS} (7 arm joints + 2 fingers); {len(bad)} of {len(rows)} rows are wrong",
            path,
            "plan for the Franka Panda (pwtf.sim.robot)",
        )
    targets = np.asarray(rows, float).reshape(-1, N_COLUMNS)
    if not np.all(np.isfinite(targets)):
        raise StageError(STAGE, "trajectory has non-finite joint values", path, "re-run the plan stage")
    steps = data.get("plan_step", [0] * len(rows))
    if len(steps) != len(rows):
        raise StageError(STAGE, f"trajectory has {len(rows)} rows but {len(steps)} plan_step entries", path)
    plan_step = np.asarray(steps, int)
    known = {s.index for s in episode.steps}
    unknown = sorted(set(plan_step.tolist()) - known)
    if unknown:
        raise StageError(
            STAGE,
            f"trajectory rows belong to plan steps {unknown[:5]} that episode.json "
            f"does not have (it has {sorted(known)}): the files are of different episodes",
            path,
            "re-run the plan stage so episode.json and trajectory.json match",
        )
    if np.any(np.diff(plan_step) < 0):
        raise StageError(STAGE, "trajectory plan_step goes backwards", path, "re-run the plan stage")
    return targets, plan_step, float(data.get("dt", 1.0 / 240.0))


def check_limits(targets: np.ndarray, robot, tol: float) -> str:
    """'' when every row is inside the robot's joint and finger limits, else the first violation."""
    from pwtf.sim.robot import FINGER_OPEN

    if len(targets) == 0:
        return ""
    lower = np.concatenate([robot.lower, [0.0, 0.0]]) - tol
    upper = np.concatenate([robot.upper, [FINGER_OPEN, FINGER_OPEN]]) + tol
    bad = (targets < lower) | (targets > upper)
    if not bad.any():
        return ""
    r, j = map(int, np.argwhere(bad)[0])
    name = f"panda_joint{j + 1}" if j < N_ARM else f"finger_joint{j - N_ARM + 1}"
    return (
        f"trajectory_out_of_limits: row {r}: {name} = {targets[r, j]:.4f} outside "
        f"[{lower[j] + tol:.4f}, {upper[j] - tol:.4f}] ({int(bad.any(1).sum())} rows out of limits)"
    )


def joint_speed_limits(robot) -> np.ndarray:
    """The arm's joint velocity limits (rad/s) from its URDF (the Franka: 2.175 x 4, 2.61 x 3)."""
    return np.array(
        [p.getJointInfo(robot.body, j, physicsClientId=robot.client)[11] for j in range(N_ARM)], float
    )


def commanded_speed_ratio(targets: np.ndarray, start_q, dt: float, vmax: np.ndarray) -> np.ndarray:
    """Per transition (start -> row 0, row 0 -> row 1, ...): max over joints of commanded speed / limit."""
    if len(targets) == 0:
        return np.zeros(0)
    q = np.vstack([np.asarray(start_q, float)[None, :N_ARM], targets[:, :N_ARM]])
    return (np.abs(np.diff(q, axis=0)) / dt / vmax).max(axis=1)


def speed_violation(targets: np.ndarray, start_q, dt: float, vmax: np.ndarray) -> str:
    """'' when no commanded transition exceeds ``vmax``, else the first violation as a failure reason."""
    if len(targets) == 0:
        return ""
    q = np.vstack([np.asarray(start_q, float)[None, :N_ARM], targets[:, :N_ARM]])
    v = np.abs(np.diff(q, axis=0)) / dt
    bad = v > vmax * (1 + 1e-9)
    if not bad.any():
        return ""
    r, j = map(int, np.argwhere(bad)[0])
    return (
        f"joint_speed_limit: row {r}: panda_joint{j + 1} commanded at {v[r, j]:.2f} rad/s, its limit is "
        f"{vmax[j]:.3f} rad/s ({int(bad.any(1).sum())} of {len(targets)} rows too fast); "
        f"set score.joint_speed=time_scale to slow the trajectory down instead"
    )


def time_scale(
    targets: np.ndarray, plan_step: np.ndarray, start_q, dt: float, vmax: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Slow the trajectory down where it is too fast: between consecutive rows (the first one against
    ``start_q``) that would move a joint faster than ``vmax``, insert ceil(ratio) - 1 rows linearly
    interpolated in joint space (arm joints; the fingers take the later row's command). The path is
    unchanged. Returns (targets, plan_step, original) where ``original`` marks the input rows."""
    ratio = commanded_speed_ratio(targets, start_q, dt, vmax)
    n = np.maximum(1, np.ceil(ratio - 1e-9)).astype(int)
    if len(targets) == 0 or n.max() <= 1:
        return targets, plan_step, np.ones(len(targets), bool)
    prev = np.vstack([np.asarray(start_q, float)[None, :N_ARM], targets[:-1, :N_ARM]])
    rows, steps, orig = [], [], []
    for i, k in enumerate(n):
        for s in range(1, k):
            row = targets[i].copy()
            row[:N_ARM] = prev[i] + (targets[i, :N_ARM] - prev[i]) * (s / k)
            rows.append(row)
            steps.append(plan_step[i])
            orig.append(False)
        rows.append(targets[i])
        steps.append(plan_step[i])
        orig.append(True)
    return np.asarray(rows), np.asarray(steps, int), np.asarray(orig, bool)


# ----------------------------------------------------------------------------- replay


def planner_gripper(episode: Episode, cfg: ScoreConfig) -> ScoreConfig:
    """``cfg`` with ``position_gain``, ``grasp_force`` and ``finger_force`` filled in where None: from
    the planner's action config recorded in episode.json (``config.action``), else the defaults of
    :class:`pwtf.sim.actions.ActionConfig`. The twin's rollouts drive the fingers with that force
    and the arm with that gain; the replay does the same."""
    import dataclasses

    from pwtf.sim.actions import ActionConfig

    action = (episode.config or {}).get("action") or {}
    default = ActionConfig()
    force = float(action.get("finger_force", default.finger_force))
    gain = float(action.get("position_gain", default.position_gain))
    return dataclasses.replace(
        cfg,
        position_gain=gain if cfg.position_gain is None else cfg.position_gain,
        grasp_force=force if cfg.grasp_force is None else cfg.grasp_force,
        finger_force=force if cfg.finger_force is None else cfg.finger_force,
    )


class Replayer:
    """Feeds trajectory rows to a loaded world's Franka, one simulation step per row.

    The arm: position control towards each row's joint targets. The fingers, ``force_stop=True``
    (the ground-truth world, the real gripper): a closing command drives them towards the row's
    target with the motor force capped at ``cfg.grasp_force``: they close until the contact force
    reaches it, then keep squeezing with it (the Franka Hand's force-controlled grasp); opening
    uses ``cfg.finger_force``. The moments both fingers press an object with ``grasp_detect`` x the
    grasp force are recorded in :attr:`grasps`. ``force_stop=False`` (the twin replay): the
    planner's law, every command with ``cfg.finger_force``. With the defaults
    (:func:`planner_gripper`) both forces are the planner's and the two laws agree.
    """

    def __init__(self, lw, cfg: ScoreConfig, force_stop: bool):
        from pwtf.sim.actions import ActionConfig
        from pwtf.sim.robot import FINGERS

        self.lw, self.cfg, self.force_stop = lw, cfg, force_stop
        default = ActionConfig()
        self.gain = default.position_gain if cfg.position_gain is None else float(cfg.position_gain)
        self.finger_force = default.finger_force if cfg.finger_force is None else float(cfg.finger_force)
        self.grasp_force = self.finger_force if cfg.grasp_force is None else float(cfg.grasp_force)
        self.robot = lw.robot
        self.fingers = FINGERS
        self.latched: list[float] | None = None
        """Finger positions at the recorded grasp that is still held (None: none held)."""
        self.grasps: list[dict] = []
        self.row = 0
        self.max_speed = np.zeros(N_ARM)
        """Largest |joint velocity| seen per arm joint after each step, rad/s."""

    def _finger_contact_force(self) -> tuple[float, float]:
        out = []
        body = self.robot.body
        for f in self.fingers:
            cs = p.getContactPoints(bodyA=body, linkIndexA=f, physicsClientId=self.lw.client)
            out.append(float(sum(c[9] for c in cs if c[2] != body)))
        return out[0], out[1]

    def _fingers(self, targets, force) -> None:
        for f, t in zip(self.fingers, targets):
            p.setJointMotorControl2(
                self.robot.body,
                f,
                p.POSITION_CONTROL,
                targetPosition=float(t),
                force=float(force),
                physicsClientId=self.lw.client,
            )

    def step(self, row: np.ndarray, step_index: int) -> None:
        cid, robot, cfg = self.lw.client, self.robot, self.cfg
        p.setJointMotorControlArray(
            robot.body,
            list(range(N_ARM)),
            p.POSITION_CONTROL,
            targetPositions=row[:N_ARM].tolist(),
            forces=robot.max_force.tolist(),
            positionGains=[self.gain] * N_ARM,
            physicsClientId=cid,
        )
        want = row[N_ARM:]
        if not self.force_stop:
            self._fingers(want, self.finger_force)
        else:
            q = np.array([p.getJointState(robot.body, f, physicsClientId=cid)[0] for f in self.fingers])
            closing = bool(np.all(want < q - 1e-4))
            self._fingers(want, self.grasp_force if closing else self.finger_force)
            if self.latched is not None and np.any(want > np.asarray(self.latched) + cfg.grasp_squeeze_m):
                self.latched = None  # an opening command releases the grasp
            if self.latched is None and closing:
                fa, fb = self._finger_contact_force()
                if min(fa, fb) >= cfg.grasp_detect * self.grasp_force:
                    self.latched = q.tolist()
                    self.grasps.append(
                        dict(row=self.row, step=step_index, width=float(q.sum()), force=float(min(fa, fb)))
                    )
        self.lw.step(1)
        self.row += 1
        v = [s[1] for s in p.getJointStates(robot.body, list(range(N_ARM)), physicsClientId=cid)]
        np.maximum(self.max_speed, np.abs(v), out=self.max_speed)

    def hold(self, row: np.ndarray, step_index: int, n: int) -> None:
        for _ in range(n):
            self.step(row, step_index)


# ----------------------------------------------------------------------------- judging


def irreversible_results(state, world: World, margin: float) -> list[str]:
    """Objects off the table (beyond its edge or below its top by ``margin``): irreversible."""
    table = next((o for o in world.objects if o.role == "table"), None)
    cx, cy, top = table.pose.position if table is not None else (0.3, 0.0, 0.0)
    hx, hy = world.table_size[0] / 2, world.table_size[1] / 2
    out = []
    for o in world.objects:
        if o.kind == "static" or o.name not in state.objects:
            continue
        x, y, z = state.objects[o.name].position
        if z < top - margin:
            out.append(f"irreversible: '{o.name}' fell below the table top (z = {z:.3f} m)")
        elif abs(x - cx) > hx + margin or abs(y - cy) > hy + margin:
            out.append(f"irreversible: '{o.name}' was knocked off the table (at x = {x:.3f}, y = {y:.3f} m)")
    return out


def broken_joints(lw, sync: bool) -> dict[str, int | None]:
    """Break-away joints of a loaded world that are broken now: 'child/name' -> the simulation step
    count at which a pull broke it (None when it is out for another reason, e.g. a restored state).
    ``sync``: re-derive each joint from geometry first (after ``restoreState``, which does not
    hold pybullet constraints: connected exactly when the child is seated)."""
    out = {}
    for key, b in lw.breakables.items():
        if sync:
            b.sync(lw.client)
        if not b.connected:
            out[key] = b.broke_at
    return out


def _rename_joint(key: str, names: dict[str, str]) -> str:
    child, _, joint = key.partition("/")
    return f"{names.get(child, child)}/{joint}"


def moved_objects(start, now, tol: float) -> set[str]:
    """Names whose base moved more than ``tol`` (m) or a joint of which moved more than ``tol``."""
    out = set()
    for n, s in now.objects.items():
        if n in start.objects and np.linalg.norm(np.subtract(s.position, start.objects[n].position)) > tol:
            out.add(n)
    for key, q in now.joints.items():
        if key in start.joints and abs(q - start.joints[key]) > tol:
            out.add(key.split("/")[0])
    return out


def _goal_objects(world: World) -> list[str]:
    return [v for k, v in world.goal.items() if k in ("object", "container") and isinstance(v, str)]


# ----------------------------------------------------------------------------- the trial


def _twin_states(tw, inp: Inputs, source: str, state_files: list[Path], cfg: ScoreConfig) -> list:
    """The twin's state (ground-truth names) after each plan step, without the ground-truth world."""
    from pwtf.plan.mpc import rename_state
    from pwtf.tasks.state import capture

    out = []
    replay = Replayer(tw.lw, cfg, force_stop=False)
    if source == "replay":
        p.restoreState(stateId=tw.state_id, physicsClientId=tw.client)
    for i, s in enumerate(inp.episode.steps):
        if source == "states":
            restore_state_file(tw.lw, state_files[i])  # with the break-away joints saved beside it
            p.performCollisionDetection(physicsClientId=tw.client)
        else:
            for r in np.flatnonzero(inp.plan_step == s.index):
                replay.step(inp.targets[r], s.index)
        out.append(rename_state(capture(tw.lw), inp.names, inp.axes))
    return out


def execute_in_world(world_json, episode_dir, cfg: ScoreConfig | None = None) -> ScoreResult:
    """Replay the episode's trajectory in the ground-truth world and judge it (see module doc)."""
    from pwtf.plan.mpc import rename_state
    from pwtf.synth import world as W
    from pwtf.tasks import get_task
    from pwtf.tasks.state import capture
    from pwtf.twin.load import load as load_twin

    cfg = cfg or ScoreConfig()
    t_all = time.perf_counter()
    timings: dict[str, float] = {}
    inp = load_inputs(world_json, episode_dir, cfg)
    ep, world = inp.episode, inp.world
    cfg = planner_gripper(ep, cfg)
    task = get_task(world.task)
    goal = world.goal
    steps_by_index = {s.index: s for s in ep.steps}

    # Ground truth with the robot where the twin has it.
    gt_world = copy.deepcopy(world)
    gt_world.robot = copy.deepcopy(inp.twin.robot)
    t0 = time.perf_counter()
    cid = W.new_client()
    tw = None
    try:
        lw = W.build_world(gt_world, cid, robot=True, base_dir=inp.world_json.parent)
        W.settle(lw)
        tw = load_twin(inp.twin_json)
        timings["load"] = time.perf_counter() - t0
        state_files = [episode_state_file(inp.episode_dir / "states", s.index + 1) for s in ep.steps]
        source = cfg.twin_source
        if source == "auto":
            source = "states" if state_files and all(map(state_file_exists, state_files)) else "replay"
        if source == "states":
            missing = [str(f) for f in state_files if not state_file_exists(f)]
            if missing:
                raise StageError(
                    STAGE,
                    f"{len(missing)} saved twin states are missing",
                    missing[0],
                    "set score.twin_source=replay or re-run the plan stage",
                )
        gt_start = capture(lw)
        twin_start = rename_state(capture(tw.lw), inp.names, inp.axes)
        # Each world's criterion against its own start (Task.bind): the twin's as the planner had it.
        goal_gt, goal_twin = task.bind(goal, gt_start), task.bind(goal, twin_start)
        limits = check_limits(inp.targets, lw.robot, cfg.limit_tolerance_rad)
        # Joint velocity limits: slow the commanded trajectory down (or refuse it), see ScoreConfig.
        vmax = joint_speed_limits(lw.robot) * cfg.joint_speed_fraction
        start_q = lw.robot.arm_q()
        ratio = commanded_speed_ratio(inp.targets, start_q, inp.dt, vmax)
        gt_targets, gt_step = inp.targets, inp.plan_step
        gt_orig = np.ones(len(inp.targets), bool)
        if not limits and cfg.joint_speed == "time_scale":
            gt_targets, gt_step, gt_orig = time_scale(inp.targets, inp.plan_step, start_q, inp.dt, vmax)
        elif not limits and cfg.joint_speed == "refuse":
            limits = speed_violation(inp.targets, start_q, inp.dt, vmax)
        speeds = (
            np.abs(np.diff(inp.targets[:, :N_ARM], axis=0)) / inp.dt if len(inp.targets) > 1 else np.zeros(1)
        )
        result = ScoreResult(
            scene=ep.scene or inp.twin.scene,
            task=world.task,
            method=cfg.method or data_layout(inp.episode_dir)[2] or ep.method,
            critic=ep.critic,
            seed=ep.seed,
            instruction=ep.instruction,
            success=False,
            reason="",
            final_progress=float(task.progress(gt_start, goal_gt)),
            success_step=None,
            twin_success=False,
            twin_final_progress=None,
            twin_source=source,
            episode_success_in_twin=ep.success_in_twin,
            critic_verdict=ep.critic_verdict,
            rows_total=int(len(inp.targets)),
            scene_check=inp.scene_check,
            max_joint_speed=float(speeds.max()) if speeds.size else 0.0,
        )
        views = {v.name: v for v in inp.twin.views}
        video_view = cfg.video_view or (ep.steps[0].view if ep.steps else "front")
        if video_view not in views and views:
            video_view = next(iter(views))
        result.video_view = video_view
        if cfg.preview_size > 0 and video_view in views:
            t2 = time.perf_counter()
            for key, w_ in (("world", lw), ("twin", tw)):
                result.previews[key] = render_rgb_seg(w_, views[video_view], cfg.preview_size, cfg.show_arm)[
                    0
                ]
            timings["preview"] = time.perf_counter() - t2
        gt_ids = dict(lw.bodies)
        twin_ids = {inp.names.get(n, n): b for n, b in tw.bodies.items()}
        gt_replay = Replayer(lw, cfg, force_stop=True)
        twin_replay = Replayer(tw.lw, cfg, force_stop=False) if source == "replay" else None
        if source == "replay":
            p.restoreState(stateId=tw.state_id, physicsClientId=tw.client)
        t_sim = t_render = 0.0
        gt_rows_done = 0
        start_count, twin_start_count = lw.step_count, tw.lw.step_count
        if limits:
            result.reason = limits
        run_steps = [] if limits else [s.index for s in ep.steps]
        if cfg.video and views and not limits:
            result.frames.append(render_rgb_seg(lw, views[video_view], cfg.video_size, cfg.video_show_arm)[0])
        error = ""
        try:
            for k in run_steps:
                rows = np.flatnonzero(gt_step == k)
                t1 = time.perf_counter()
                if twin_replay is not None:
                    for r in np.flatnonzero(inp.plan_step == k):
                        twin_replay.step(inp.targets[r], k)
                for r in rows:
                    gt_replay.step(gt_targets[r], k)
                    result.rows_executed += int(gt_orig[r])
                    gt_rows_done += 1
                    if cfg.video and views and gt_rows_done % max(cfg.video_every, 1) == 0:
                        t_sim += time.perf_counter() - t1
                        t2 = time.perf_counter()
                        result.frames.append(
                            render_rgb_seg(lw, views[video_view], cfg.video_size, cfg.video_show_arm)[0]
                        )
                        t_render += time.perf_counter() - t2
                        t1 = time.perf_counter()
                last = k == run_steps[-1]
                if last and cfg.settle_steps > 0 and len(rows):
                    gt_replay.hold(gt_targets[rows[-1]], k, cfg.settle_steps)
                if source == "states":
                    restore_state_file(tw.lw, state_files[run_steps.index(k)])
                    p.performCollisionDetection(physicsClientId=tw.client)
                t_sim += time.perf_counter() - t1
                gt_state = capture(lw)
                twin_state = rename_state(capture(tw.lw), inp.names, inp.axes)
                plan_step = steps_by_index[k]
                gt_now = broken_joints(lw, sync=False)
                twin_now = {
                    _rename_joint(key, inp.names): at for key, at in broken_joints(tw.lw, sync=False).items()
                }
                for key, at in gt_now.items():
                    if key not in result.broken:
                        n = (at - start_count) if at is not None else lw.step_count - start_count
                        result.broken[key] = dict(step=k, sim_step=int(n), time_s=round(n * inp.dt, 4))
                for key, at in twin_now.items():
                    if key not in result.twin_broken:
                        result.twin_broken[key] = dict(step=k)
                        if source == "replay" and at is not None:
                            n = at - twin_start_count
                            result.twin_broken[key].update(sim_step=int(n), time_s=round(n * inp.dt, 4))
                rec = StepRecord(
                    step=k,
                    subtask=plan_step.subtask,
                    view=plan_step.view,
                    rows=int(len(rows)),
                    success=bool(task.success(gt_state, goal_gt)),
                    progress=float(task.progress(gt_state, goal_gt)),
                    twin_success=bool(task.success(twin_state, goal_twin)),
                    twin_progress=float(task.progress(twin_state, goal_twin)),
                    episode_success_in_twin=plan_step.success_in_twin,
                    irreversible=irreversible_results(gt_state, world, cfg.fall_margin_m),
                    broken=sorted(gt_now),
                    twin_broken=sorted(twin_now),
                )
                for msg in rec.irreversible:
                    if msg not in result.irreversible:
                        result.irreversible.append(msg)
                if rec.success and result.success_step is None:
                    result.success_step = k
                if cfg.fidelity and plan_step.view in views:
                    t2 = time.perf_counter()
                    view = views[plan_step.view]
                    img_w, seg_w = render_rgb_seg(lw, view, cfg.fidelity_size, cfg.show_arm)
                    img_t, seg_t = render_rgb_seg(tw, view, cfg.fidelity_size, cfg.show_arm)
                    moved = moved_objects(gt_start, gt_state, cfg.moved_tolerance_m)
                    moved |= moved_objects(twin_start, twin_state, cfg.moved_tolerance_m)
                    objs = sorted((moved | set(_goal_objects(world))) & set(gt_ids) & set(twin_ids))
                    rec.psnr = psnr(img_t, img_w)
                    rec.iou = object_ious(seg_t, twin_ids, seg_w, gt_ids, objs)
                    rec.iou_mean = mean_or_none(rec.iou.values())
                    result.images.append({"step": k, "twin": img_t, "world": img_w})
                    t_render += time.perf_counter() - t2
                result.steps.append(rec)
                result.final_progress = rec.progress
                result.twin_final_progress = rec.twin_progress
        except StageError:
            raise
        except Exception as exc:  # noqa: BLE001 - a trial that crashes is a recorded failure
            error = f"execution_error: {type(exc).__name__}: {exc}"
        result.grasps = gt_replay.grasps
        result.gripper = {
            "grasp_force": gt_replay.grasp_force,
            "finger_force": gt_replay.finger_force,
            "position_gain": gt_replay.gain,
        }
        result.joint_speed = {
            "mode": cfg.joint_speed,
            "limits_rad_s": [round(float(v), 4) for v in vmax],
            "max_commanded_ratio": float(ratio.max()) if ratio.size else 0.0,
            "rows_too_fast": int((ratio > 1 + 1e-9).sum()),
            "max_commanded_ratio_scaled": float(
                commanded_speed_ratio(gt_targets, start_q, inp.dt, vmax).max() if len(gt_targets) else 0.0
            ),
            "rows_inserted": int(len(gt_targets) - len(inp.targets)),
            "max_executed_rad_s": [round(float(v), 4) for v in gt_replay.max_speed],
            "max_executed_ratio": float((gt_replay.max_speed / vmax).max()),
        }
        if cfg.video and views and result.frames and gt_rows_done % max(cfg.video_every, 1):
            result.frames.append(render_rgb_seg(lw, views[video_view], cfg.video_size, cfg.video_show_arm)[0])
        final = result.steps[-1] if result.steps else None
        if cfg.success_when == "final":
            gt_ok = bool(final and final.success)
            twin_ok = bool(final and final.twin_success)
        else:
            gt_ok = result.success_step is not None
            twin_ok = any(s.twin_success for s in result.steps)
        if not result.steps and not limits:
            # Nothing executed: judge the start state (a task already solved stays solved).
            gt_ok = bool(task.success(gt_start, goal_gt))
            twin_ok = bool(task.success(twin_start, goal_twin))
            result.twin_final_progress = float(task.progress(twin_start, goal_twin))
        if limits and ep.steps:
            # The arm refuses the trajectory; the twin's verdict is still worth reporting.
            twin_states = _twin_states(tw, inp, source, state_files, cfg)
            verdicts = [bool(task.success(s, goal_twin)) for s in twin_states]
            twin_ok = verdicts[-1] if cfg.success_when == "final" else any(verdicts)
            result.twin_final_progress = float(task.progress(twin_states[-1], goal_twin))
        result.twin_success = twin_ok
        if limits:
            result.success = False
        elif error:
            result.success = False
            result.reason = error
        elif result.irreversible:
            result.success = False
            result.reason = result.irreversible[0]
        elif gt_ok:
            result.success = True
        else:
            twin_note = "it held in the twin" if twin_ok else "it did not hold in the twin either"
            if not ep.steps or len(inp.targets) == 0:
                result.reason = "empty_trajectory: the episode executed no motion"
            else:
                result.reason = (
                    f"criterion_not_met: '{task.name}' never held in the ground-truth world after "
                    f"{len(result.steps)} steps (final progress {result.final_progress:.3f}); {twin_note}"
                )
        timings["simulate"] = t_sim
        timings["render"] = t_render
        timings["total"] = time.perf_counter() - t_all
        result.timings_s = timings
        return result
    finally:
        if tw is not None:
            tw.close()
        if p.isConnected(cid):
            p.disconnect(cid)
