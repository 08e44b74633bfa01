"""The benchmark suite: trials = scenes x planning seeds x methods, each planned, executed in the
ground-truth world and judged; cached per trial, so a rerun resumes from what exists.

    python -m pwtf.score.run_suite --protocol ci|default [--task T ...] [--scene S ...]
        [--methods M ...] [--seeds 0 1] [--profile ci|default|gpu] [--set KEY=VALUE ...]
        [--suite-dir suite] [--out data/results/<protocol>] [--retry-failed] [--dry-run] [--cached-only]
        [--until HH:MM]

Methods are Hydra presets, ``conf/method/<name>.yaml`` (composed as ``+method=<name>`` on top of the
scene and the profile): ``full`` (reconstructed twin), ``gt_twin`` (ground-truth twin: the
reconstruction upper bound), ``random`` (negative control), the ablations ``wo_views``,
``wo_subtasks``, ``wo_cem`` and ``openai`` (a real VLM). The planning seed sets ``plan.mpc.seed`` and
``plan.critic.seed``.

Protocols (:data:`PROTOCOLS`): ``ci`` -- one layout per task (``<task>_s0``), one seed, oracle
methods only; ``default`` -- the paper's table: 8 tasks x 5 layouts x 2 seeds for ``full`` and
``gt_twin`` (and ``openai`` when a server is configured), the ablations and ``random`` on two layouts
per task.

Each trial has a key: the hash of its resolved plan and score configs, the scene, the seed and the
bytes of the world.json and twin.json it uses. It lives in
``<suite-dir>/trials/<scene>/<method>/seed<k>-<key>/`` (``trial.json``, ``episode/``, ``score/``
with ``metrics.json`` and ``report.html``), outside DVC's outputs. A trial whose ``trial.json``
exists is not rerun (``--retry-failed`` reruns the ones that broke). The small results go to
``data/results/<protocol>/`` (:func:`pwtf.score.suite.write_results`).

Statuses: ``scored`` (success or failure in the ground-truth world, with its reason), ``error``
(planning or scoring broke: counted as a failure with the error as reason), ``not_run`` (a
prerequisite is missing: no reconstructed twin, no VLM server, an ablation flag the planner does
not have yet) and ``not_applicable`` (``w/o views`` under the oracle, which never looks at images).
The last two are listed, with their reason, but not counted.

Worlds: ``data/scenes/<S>/gt/world.json`` (and ``data/twin_gt/<S>/twin.json``) when the scan
exists; otherwise the world is generated from the task registry and the scene config (no scan
video) and its ground-truth twin exported, under ``<suite-dir>/worlds/``. Reconstructed twins come
only from ``data/twin/<S>/twin.json``.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import os
import shutil
import sys
import time
import traceback
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from pwtf.io import StageError, dumps, write_json
from pwtf.plan.provenance import file_sha256

STAGE = "score"
ABLATION_FLAGS = ("mpc.fixed_view", "mpc.use_subtasks", "mpc.cem.refit")
"""The planner's ablation switches (pwtf.plan.mpc): a preset using one the planner lacks is not run."""


@dataclass(frozen=True)
class Group:
    methods: tuple[str, ...]
    layouts: tuple[int, ...]
    seeds: tuple[int, ...]


@dataclass(frozen=True)
class Protocol:
    name: str
    groups: tuple[Group, ...]
    profile: str
    """Profile (conf/profile) the trials are composed with unless --profile says otherwise."""
    note: str = ""


ALL_LAYOUTS = (0, 1, 2, 3, 4)
PROTOCOLS = {
    "ci": Protocol(
        "ci",
        (Group(("full", "gt_twin"), (0,), (0,)),),
        "ci",
        "one layout per task, oracle critic only",
    ),
    "default": Protocol(
        "default",
        (
            Group(("full", "gt_twin", "openai"), ALL_LAYOUTS, (0, 1)),
            Group(("wo_views", "wo_subtasks", "wo_cem", "random"), (0, 1), (0, 1)),
        ),
        "default",
        "8 tasks x 5 layouts x 2 planning seeds for full, gt_twin (and openai); ablations and random "
        "on layouts 0 and 1",
    ),
}


@dataclass
class TrialSpec:
    scene: str
    task: str
    method: str
    seed: int


@dataclass
class TrialOutcome:
    spec: TrialSpec
    status: str
    success: bool
    reason: str
    key: str = ""
    folder: str = ""
    cached: bool = False
    timings_s: dict = field(default_factory=dict)
    twin_success: bool | None = None


# ----------------------------------------------------------------------------- planning the suite


def trial_specs(
    protocol: Protocol,
    tasks: Sequence[str] = (),
    scenes: Sequence[str] = (),
    methods: Sequence[str] = (),
    seeds: Sequence[int] = (),
) -> list[TrialSpec]:
    """The protocol's trials, filtered by task, scene, method and seed (empty = all)."""
    from pwtf.config import available
    from pwtf.tasks import known_tasks

    known = set(known_tasks())
    bad = sorted(set(tasks) - known)
    if bad:
        raise StageError(STAGE, f"unknown task(s) {bad}; known: {sorted(known)}")
    bad = sorted(set(methods) - set(available("method")))
    if bad:
        raise StageError(
            STAGE,
            f"unknown method(s) {bad}; known: {available('method')}",
            "conf/method",
            "add conf/method/<name>.yaml or pick a known one",
        )
    have_scenes = set(available("scene"))
    bad = sorted(set(scenes) - have_scenes)
    if bad:
        raise StageError(STAGE, f"unknown scene(s) {bad}", "conf/scene")
    out = []
    for task in sorted(known):
        if tasks and task not in tasks:
            continue
        for g in protocol.groups:
            for layout in g.layouts:
                scene = f"{task}_s{layout}"
                if scenes and scene not in scenes:
                    continue
                if scene not in have_scenes:
                    raise StageError(
                        STAGE, f"protocol {protocol.name} needs conf/scene/{scene}.yaml", "conf/scene"
                    )
                for m in g.methods:
                    if methods and m not in methods:
                        continue
                    for s in seeds or g.seeds:
                        out.append(TrialSpec(scene, task, m, int(s)))
    # Methods named explicitly that the protocol does not list run on its first group's layouts and seeds.
    listed = {m for g in protocol.groups for m in g.methods}
    extra = [m for m in methods if m not in listed]
    if extra:
        g0 = protocol.groups[0]
        for task in sorted(known):
            if tasks and task not in tasks:
                continue
            for layout in g0.layouts:
                scene = f"{task}_s{layout}"
                if (scenes and scene not in scenes) or scene not in have_scenes:
                    continue
                out.extend(TrialSpec(scene, task, m, int(s)) for m in extra for s in seeds or g0.seeds)
    # Scenes given explicitly but outside the protocol's layouts still run (one scene, all methods).
    for scene in scenes:
        if any(t.scene == scene for t in out):
            continue
        task = next((t for t in sorted(known, key=len, reverse=True) if scene.startswith(t + "_")), "")
        if not task or (tasks and task not in tasks):
            continue
        for g in protocol.groups[:1]:
            for m in list(g.methods) + extra:
                if not methods or m in methods:
                    out.extend(TrialSpec(scene, task, m, int(s)) for s in seeds or g.seeds)
    return out


# ----------------------------------------------------------------------------- worlds and twins


def _digest(data) -> str:
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()


def ground_truth(cfg, data_root: Path, suite_dir: Path) -> tuple[Path, Path, str]:
    """(world.json, ground-truth twin.json, where from) for the composed scene ``cfg``.

    The scan's world (data/scenes/<S>/gt/world.json) and data/twin_gt/<S>/twin.json when they
    exist; otherwise the world is generated from the task registry and the scene config (no video)
    and its twin exported, once, under ``suite_dir``/worlds/<S>-<hash>/."""
    from omegaconf import OmegaConf

    from pwtf.config import as_dataclass
    from pwtf.twin.export_gt import GtTwinConfig, export_ground_truth_twin

    scene = cfg.scene.name
    gt_cfg = as_dataclass(GtTwinConfig, cfg.twin.gt)
    scan_world = data_root / "scenes" / scene / "gt" / "world.json"
    if scan_world.is_file():
        twin = data_root / "twin_gt" / scene / "twin.json"
        if twin.is_file() and not _stale_gt_twin(scan_world, twin):
            return scan_world, twin, "scan"
        # None yet, or exported from an older world.json (issue 8): the suite exports its own.
        folder = suite_dir / "worlds" / f"{scene}-scan-{file_sha256(scan_world)[:10]}"
        twin = folder / "twin_gt" / "twin.json"
        if not twin.is_file():
            export_ground_truth_twin(scan_world, folder / "twin_gt", scene, gt_cfg)
        return scan_world, twin, "scan (twin exported by the suite)"
    from pwtf.synth.scan import coerce
    from pwtf.synth.scene import SceneConfig, generate_world

    scene_cfg = coerce(SceneConfig, cfg.scene, "scene")
    square = float(OmegaConf.select(cfg, "scan.board_square_m", default=0) or 0)
    if square > 0:  # as the scan stage does
        scene_cfg = dataclasses.replace(scene_cfg, board_square_m=square)
    key = _digest({"scene": dataclasses.asdict(scene_cfg), "twin_gt": dataclasses.asdict(gt_cfg)})[:10]
    folder = suite_dir / "worlds" / f"{scene}-{key}"
    world, twin = folder / "world" / "world.json", folder / "twin_gt" / "twin.json"
    if not (world.is_file() and twin.is_file()):
        shutil.rmtree(folder, ignore_errors=True)
        tmp = folder.with_name(folder.name + ".tmp")
        shutil.rmtree(tmp, ignore_errors=True)
        generate_world(scene_cfg, tmp / "world")
        export_ground_truth_twin(tmp / "world" / "world.json", tmp / "twin_gt", scene, gt_cfg)
        tmp.rename(folder)
    return world, twin, "generated from the task registry (no scan)"


def _stale_gt_twin(world_json: Path, twin_json: Path) -> str:
    """'' when the ground-truth twin was exported from this world.json (every object at its pose)."""
    from pwtf import schemas
    from pwtf.plan.mpc import role_name_map
    from pwtf.schemas import Twin, World
    from pwtf.score.execute import ScoreConfig, stale_gt_twin

    world = schemas.load(world_json, World, stage=STAGE)
    twin = schemas.load(twin_json, Twin, stage=STAGE)
    c = ScoreConfig()
    return stale_gt_twin(
        world, twin, role_name_map(world, twin), c.gt_twin_tolerance_m, c.gt_twin_tolerance_rad
    )


# ----------------------------------------------------------------------------- one trial


def _has_field(dotted: str) -> bool:
    """Whether pwtf.plan.mpc.MpcConfig has the (mpc.-prefixed) dotted field."""
    from pwtf.plan.mpc import MpcConfig

    cls = MpcConfig
    parts = dotted.split(".")[1:]
    for i, name in enumerate(parts):
        fields = {f.name: f for f in dataclasses.fields(cls)}
        if name not in fields:
            return False
        if i < len(parts) - 1:
            default = fields[name].default_factory  # nested configs are default_factory dataclasses
            cls = type(default()) if callable(default) else None
            if cls is None or not dataclasses.is_dataclass(cls):
                return False
    return True


def compose_trial(spec: TrialSpec, profile: str, overrides: Sequence[str] = ()):
    """The trial's full config: scene + profile + the method preset + the seed + ``overrides``."""
    from omegaconf import OmegaConf

    from pwtf.config import compose

    args = [f"+method={spec.method}", f"plan.mpc.seed={spec.seed}", f"plan.critic.seed={spec.seed}"]
    cfg = compose(spec.scene, profile, args + list(overrides))
    if cfg.plan.critic.backend == "openai":
        if os.environ.get("PWTF_VLM_BASE_URL"):
            OmegaConf.update(cfg, "plan.critic.openai.base_url", os.environ["PWTF_VLM_BASE_URL"])
        if os.environ.get("PWTF_VLM_MODEL"):
            OmegaConf.update(cfg, "plan.critic.openai.model", os.environ["PWTF_VLM_MODEL"])
    return cfg


def why_not(cfg, data_root: Path) -> tuple[str, str]:
    """('not_applicable' | 'not_run', reason) when the trial cannot or need not run, else ('', '')."""
    from omegaconf import OmegaConf

    plan = cfg.plan
    backend = plan.critic.backend
    fixed_view = OmegaConf.select(cfg, "plan.mpc.fixed_view", default="")
    if fixed_view and backend == "oracle":
        return "not_applicable", (
            "w/o views under the oracle critic: the oracle scores simulated states and never looks at "
            "the rendered views"
        )
    for flag in ABLATION_FLAGS:
        if OmegaConf.select(cfg, f"plan.{flag}", default=None) is not None and not _has_field(flag):
            return "not_run", f"plan.{flag} is not (yet) a setting of pwtf.plan.mpc.MpcConfig"
    if backend == "openai" and not OmegaConf.select(cfg, "plan.critic.openai.base_url", default=None):
        return "not_run", (
            "no VLM server configured: set $PWTF_VLM_BASE_URL (an OpenAI-compatible server's /v1 root) "
            "or plan.critic.openai.base_url"
        )
    if plan.twin == "reconstruction":
        twin = data_root / "twin" / cfg.scene.name / "twin.json"
        if not twin.is_file():
            return "not_run", f"no reconstructed twin, run `dvc repro twin@{cfg.scene.name}`"
    return "", ""


def _plain(node):
    from omegaconf import OmegaConf

    return OmegaConf.to_container(node, resolve=True)


def trial_key(spec: TrialSpec, cfg, world_json: Path | None, twin_json: Path | None) -> tuple[str, dict]:
    """(key, what it hashes): the resolved plan and score configs (the critic cache folder aside),
    scene, method, seed and the world's and twin's bytes."""
    plan = _plain(cfg.plan)
    plan.get("critic", {}).pop("cache_dir", None)
    data = {
        "scene": spec.scene,
        "method": spec.method,
        "seed": spec.seed,
        "plan": plan,
        "score": _plain(cfg.score),
        "world_sha256": file_sha256(world_json) if world_json else None,
        "twin_sha256": file_sha256(twin_json) if twin_json else None,
        "code_sha256": code_digest(),
    }
    return _digest(data)[:12], data


# The packages whose code decides a trial's outcome: a change there must not reuse old trials.
_OUTCOME_CODE = ("plan", "sim", "tasks", "score", "vlm", "twin", "synth", "schemas.py")


@functools.lru_cache(maxsize=1)
def code_digest() -> str:
    """sha256 over the source files of the packages that decide a trial's outcome."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for name in _OUTCOME_CODE:
        path = root / name
        files = [path] if path.is_file() else sorted(path.rglob("*.py"))
        for f in files:
            h.update(str(f.relative_to(root)).encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def _score_config(cfg, spec: TrialSpec, twin_json, data_root: Path) -> dict:
    """The score stage's config for one trial: the composed score section, judged against the
    trial's twin under the trial's method name."""
    score_cfg = _plain(cfg.score)
    score_cfg.pop("method", None)
    score_cfg.update(
        twin_json=str(twin_json), method=spec.method, data_root=str(data_root), twin=cfg.plan.twin
    )
    return score_cfg


def run_trial(
    spec: TrialSpec,
    profile: str,
    overrides: Sequence[str],
    data_root: Path,
    suite_dir: Path,
    retry_failed: bool = False,
    cached_only: bool = False,
) -> TrialOutcome:
    """Plan, execute and judge one trial, or return its cached outcome. Never raises for a trial
    that breaks: the error is the recorded reason. ``cached_only``: a trial not in the cache is
    reported 'not_run' instead of being run."""
    t_all = time.perf_counter()
    timings: dict[str, float] = {}
    try:
        cfg = compose_trial(spec, profile, overrides)
    except StageError as exc:
        return TrialOutcome(spec, "error", False, f"config: {exc}", timings_s=timings)
    status, reason = why_not(cfg, data_root)
    if status:
        key, _ = trial_key(spec, cfg, None, None)
        return TrialOutcome(spec, status, False, reason, key)
    t0 = time.perf_counter()
    try:
        world_json, gt_twin, world_source = ground_truth(cfg, data_root, suite_dir)
    except Exception as exc:  # noqa: BLE001 - a world that cannot be built is a recorded failure
        return TrialOutcome(spec, "error", False, f"world: {type(exc).__name__}: {exc}")
    timings["world"] = time.perf_counter() - t0
    twin_json = gt_twin if cfg.plan.twin == "ground_truth" else data_root / "twin" / spec.scene / "twin.json"
    key, keyed = trial_key(spec, cfg, world_json, twin_json)
    folder = suite_dir / "trials" / spec.scene / spec.method / f"seed{spec.seed}-{key}"
    record = folder / "trial.json"
    if record.is_file():
        try:
            old = json.loads(record.read_text())
        except (OSError, ValueError):
            old = None
        if old and old.get("key") == key and not (retry_failed and old.get("status") == "error"):
            return TrialOutcome(
                spec,
                old["status"],
                bool(old.get("success")),
                old.get("reason", ""),
                key,
                str(folder),
                True,
                old.get("timings_s", {}),
                old.get("twin_success"),
            )
    if cached_only:
        return TrialOutcome(
            spec,
            "not_run",
            False,
            "not run yet: outside the time budget of the runs so far (run the suite again to fill it)",
            key,
        )
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    status, success, reason, twin_success, metrics, episode_info = "error", False, "", None, None, {}
    stage = "plan"
    try:
        from pwtf.config import as_dataclass
        from pwtf.plan.mpc import MpcConfig, plan
        from pwtf.score.stage import main as score_main

        t0 = time.perf_counter()
        mpc = as_dataclass(MpcConfig, cfg.plan.mpc)
        ep = plan(twin_json, world_json, folder / "episode", _plain(cfg.plan.critic), mpc, scene=spec.scene)
        timings["plan"] = time.perf_counter() - t0
        episode_info = {
            "steps": len(ep.steps),
            "success_in_twin": ep.success_in_twin,
            "critic": ep.critic,
            "wall_time_s": ep.wall_time_s,
        }
        stage = "score"
        t0 = time.perf_counter()
        score_cfg = _score_config(cfg, spec, twin_json, data_root)
        metrics = score_main(world_json, folder / "episode", folder / "score", score_cfg, scene=spec.scene)
        timings["score"] = time.perf_counter() - t0
        status, success, reason = "scored", bool(metrics["success"]), metrics.get("reason", "")
        twin_success = metrics.get("twin_success")
    except Exception as exc:  # noqa: BLE001 - a trial that breaks is a recorded failure, never dropped
        reason = f"{stage} failed: {type(exc).__name__}: {exc}".strip()
        (folder / "error.txt").write_text(traceback.format_exc())
    timings["total"] = time.perf_counter() - t_all
    write_json(
        record,
        {
            "schema": "pwtf.trial",
            "version": 1,
            "key": key,
            "status": status,
            "success": success,
            "reason": reason,
            "twin_success": twin_success,
            "scene": spec.scene,
            "task": spec.task,
            "method": spec.method,
            "seed": spec.seed,
            "profile": profile,
            "overrides": list(overrides),
            "world_json": str(world_json),
            "world_source": world_source,
            "twin_json": str(twin_json),
            "episode": episode_info,
            "timings_s": {k: round(v, 3) for k, v in timings.items()},
            "score_timings_s": (metrics or {}).get("timings_s", {}),
            "config": keyed,
        },
        STAGE,
    )
    return TrialOutcome(spec, status, success, reason, key, str(folder), False, timings, twin_success)


# ----------------------------------------------------------------------------- the suite


def _trial_row(o: TrialOutcome):
    from pwtf.score.suite import Trial

    metrics = Path(o.folder) / "score" / "metrics.json" if o.folder else None
    return Trial(
        scene=o.spec.scene,
        task=o.spec.task,
        method=o.spec.method,
        success=o.success,
        reason=o.reason,
        twin_success=o.twin_success,
        path=str(metrics) if metrics and metrics.is_file() else "",
        status=o.status,
        seed=o.spec.seed,
        timings_s={k: round(float(v), 3) for k, v in (o.timings_s or {}).items()},
    )


def plan_settings(profile: str, overrides: Sequence[str], scene: str = "cucumber_basket_s0") -> dict:
    """The planner settings the trials run with (for the results files)."""
    from pwtf.config import compose

    cfg = compose(scene, profile, list(overrides))
    mpc = _plain(cfg.plan.mpc)
    cem = mpc.get("cem", {})
    return {
        "max_steps": mpc.get("max_steps"),
        "time_budget_s": mpc.get("time_budget_s"),
        "cem_samples": cem.get("samples"),
        "cem_iterations": cem.get("iterations"),
        "cem_group": cem.get("group"),
        "cem_scored": cem.get("scored"),
        "render_size": cem.get("render_size"),
        "score": {k: v for k, v in _plain(cfg.score).items() if k not in ("method", "twin")},
    }


def from_records(
    specs: Sequence[TrialSpec], profile: str, overrides: Sequence[str], data_root: Path, suite_dir: Path
) -> list[TrialOutcome]:
    """Outcomes from the trial records as they ran (newest ``trial.json`` per scene, method and seed
    with the same profile and overrides), whatever the current config hashes to; trials without one
    get their not-run or not-applicable reason (one compose per method) or 'not run yet'."""
    reasons: dict[str, tuple[str, str, str]] = {}
    out = []
    for spec in specs:
        recs = []
        for f in (suite_dir / "trials" / spec.scene / spec.method).glob(f"seed{spec.seed}-*/trial.json"):
            try:
                r = json.loads(f.read_text())
            except (OSError, ValueError):
                continue
            if r.get("profile") == profile and r.get("overrides") == list(overrides):
                recs.append((f.stat().st_mtime, str(f.parent), r))
        if recs:
            _, folder, r = max(recs, key=lambda x: x[0])
            out.append(
                TrialOutcome(
                    spec,
                    r["status"],
                    bool(r.get("success")),
                    r.get("reason", ""),
                    r.get("key", ""),
                    folder,
                    True,
                    r.get("timings_s", {}),
                    r.get("twin_success"),
                )
            )
            continue
        if spec.method not in reasons:
            cfg = compose_trial(spec, profile, overrides)
            reasons[spec.method] = (*why_not(cfg, data_root), cfg.plan.twin)
        status, reason, twin = reasons[spec.method]
        if twin == "reconstruction" and status in ("", "not_run") and "reconstructed twin" in (reason or "x"):
            status, reason = why_not_twin(spec.scene, data_root)
        if not status:
            status, reason = "not_run", "outside the time budget of the runs so far"
        out.append(TrialOutcome(spec, status, False, reason))
    return out


def rescore_records(
    specs: Sequence[TrialSpec],
    profile: str,
    overrides: Sequence[str],
    data_root: Path,
    suite_dir: Path,
    progress: bool = True,
) -> int:
    """Re-execute the kept episodes of the newest trial records in the ground-truth world with the
    current scoring code (planning is not rerun), updating each ``trial.json`` with the new verdict
    and what it replaced. For a fix in execution or judging, where replanning would cost hours."""
    from tqdm import tqdm

    from pwtf.score.stage import main as score_main

    todo = []
    for o in from_records(specs, profile, overrides, data_root, suite_dir):
        folder = Path(o.folder) if o.folder else None
        if o.status == "scored" and folder is not None and (folder / "episode" / "episode.json").is_file():
            todo.append((o.spec, folder))
    for spec, folder in tqdm(todo, desc="rescore", unit="trial", disable=not progress):
        record = folder / "trial.json"
        r = json.loads(record.read_text())
        cfg = compose_trial(spec, profile, overrides)
        score_cfg = _score_config(cfg, spec, r["twin_json"], data_root)
        t0 = time.perf_counter()
        try:
            metrics = score_main(
                r["world_json"], folder / "episode", folder / "score", score_cfg, scene=spec.scene
            )
            new = {
                "status": "scored",
                "success": bool(metrics["success"]),
                "reason": metrics.get("reason", ""),
            }
            new["twin_success"] = metrics.get("twin_success")
        except Exception as exc:  # noqa: BLE001 - a trial that breaks is a recorded failure
            new = {
                "status": "error",
                "success": False,
                "reason": f"score failed: {type(exc).__name__}: {exc}",
            }
            new["twin_success"] = None
        previous = {k: r.get(k) for k in ("status", "success", "reason", "twin_success")}
        r.update(new)
        r.setdefault("timings_s", {})["score"] = round(time.perf_counter() - t0, 3)
        r["rescored"] = {
            "code_sha256": code_digest(),
            "at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "previous": previous,
        }
        write_json(record, r, STAGE)
    return len(todo)


def why_not_twin(scene: str, data_root: Path) -> tuple[str, str]:
    if (data_root / "twin" / scene / "twin.json").is_file():
        return "not_run", "outside the time budget of the runs so far"
    return "not_run", f"no reconstructed twin, run `dvc repro twin@{scene}`"


def run(
    protocol: str | Protocol = "ci",
    tasks: Sequence[str] = (),
    scenes: Sequence[str] = (),
    methods: Sequence[str] = (),
    seeds: Sequence[int] = (),
    profile: str | None = None,
    overrides: Sequence[str] = (),
    data_root="data",
    suite_dir="suite",
    out_dir=None,
    retry_failed: bool = False,
    cached_only: bool = False,
    until: float | None = None,
    records: bool = False,
    progress: bool = True,
    write: bool = True,
    rescore: bool = False,
) -> tuple[list[TrialOutcome], dict]:
    """Run (or resume) a protocol; write the results; return the outcomes and the output paths.

    ``until`` (epoch seconds): start no trial after it; the rest are reported as not run."""
    from tqdm import tqdm

    from pwtf.score.suite import write_results

    if isinstance(protocol, Protocol):
        proto, protocol = protocol, protocol.name
    elif protocol in PROTOCOLS:
        proto = PROTOCOLS[protocol]
    else:
        raise StageError(STAGE, f"unknown protocol {protocol!r}; known: {sorted(PROTOCOLS)}")
    profile = profile or proto.profile
    data_root, suite_dir = Path(data_root), Path(suite_dir)
    out_dir = Path(out_dir) if out_dir else data_root / "results" / protocol
    specs = trial_specs(proto, tasks, scenes, methods, seeds)
    outcomes = []
    if rescore:
        rescore_records(specs, profile, overrides, data_root, suite_dir, progress)
        records = True
    if records:
        outcomes = from_records(specs, profile, overrides, data_root, suite_dir)
        specs = []
    bar = tqdm(specs, desc=f"suite {protocol}", unit="trial", disable=not progress)
    t0 = time.perf_counter()
    for spec in bar:
        bar.set_postfix_str(f"{spec.scene} {spec.method} seed {spec.seed}")
        late = until is not None and time.time() >= until
        o = run_trial(spec, profile, overrides, data_root, suite_dir, retry_failed, cached_only or late)
        outcomes.append(o)
        if progress:
            tag = "cached" if o.cached else f"{o.timings_s.get('total', 0):.0f} s"
            verdict = o.status if o.status != "scored" else ("success" if o.success else "failure")
            bar.write(f"{spec.scene} {spec.method} seed {spec.seed}: {verdict} ({tag}) {o.reason[:120]}")
    paths = {}
    if write:
        meta = {
            "protocol": protocol,
            "protocol_note": proto.note,
            "profile": profile,
            "overrides": list(overrides),
            "filters": {
                "tasks": list(tasks),
                "scenes": list(scenes),
                "methods": list(methods),
                "seeds": list(seeds),
            },
            "plan_settings": plan_settings(profile, overrides),
            "trials_total": len(outcomes),
            "trials_run_now": sum(not o.cached and o.status in ("scored", "error") for o in outcomes),
            "trials_counted": sum(o.status in ("scored", "error") for o in outcomes),
            "collected": "from the trial records as they ran (--from-records: newest trial.json per "
            "scene, method, seed with this profile and overrides; their config and code may predate "
            "later commits)"
            + (
                "; episodes re-executed and judged with the current scoring code (--rescore)"
                if rescore
                else ""
            )
            if records
            else "trials whose key matches the current config",
            "wall_time_s": round(time.perf_counter() - t0, 1),
            "command": "python -m pwtf.score.run_suite " + " ".join(sys.argv[1:]) if sys.argv[1:] else "",
        }
        paths = write_results([_trial_row(o) for o in outcomes], out_dir, meta, data_root=data_root)
    return outcomes, paths


def main(argv: Iterable[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m pwtf.score.run_suite", description=__doc__.split("\n")[0])
    ap.add_argument("--protocol", default="ci", choices=sorted(PROTOCOLS))
    ap.add_argument("--task", nargs="*", default=[], help="only these tasks")
    ap.add_argument("--scene", nargs="*", default=[], help="only these scenes (conf/scene/<name>)")
    ap.add_argument("--methods", nargs="*", default=[], help="only these methods (conf/method/<name>)")
    ap.add_argument(
        "--seeds", nargs="*", type=int, default=[], help="planning seeds (default: the protocol's)"
    )
    ap.add_argument("--profile", default=None, help="conf/profile/<name> (default: the protocol's)")
    ap.add_argument(
        "--set", nargs="*", default=[], metavar="KEY=VALUE", help="Hydra overrides for every trial"
    )
    ap.add_argument("--data-root", default="data")
    ap.add_argument("--suite-dir", default="suite", help="per-trial folders (outside DVC's outputs)")
    ap.add_argument("--out", default=None, help="results folder (default data/results/<protocol>)")
    ap.add_argument(
        "--retry-failed", action="store_true", help="rerun trials whose planning or scoring broke"
    )
    ap.add_argument("--dry-run", action="store_true", help="list the trials and exit")
    ap.add_argument(
        "--until", default=None, metavar="HH:MM", help="start no trial after the next such UTC time"
    )
    ap.add_argument(
        "--from-records",
        action="store_true",
        help="run nothing: the table from the trial records as they ran (newest per trial, any key)",
    )
    ap.add_argument(
        "--rescore",
        action="store_true",
        help="plan nothing: re-execute the newest records' episodes with the current scoring code, "
        "update their trial.json, then the table as --from-records",
    )
    ap.add_argument(
        "--cached-only",
        action="store_true",
        help="run nothing: write the results from the cached trials, the others listed as not run",
    )
    args = ap.parse_args(list(argv) if argv is not None else None)
    until = None
    if args.until:
        import datetime as dt

        hh, mm = map(int, args.until.split(":"))
        now = dt.datetime.now(dt.UTC)
        at = now.replace(hour=hh, minute=mm, second=0, microsecond=0)
        if at <= now:  # the next such time: 00:45 given at 23:30 means after midnight
            at += dt.timedelta(days=1)
        until = at.timestamp()
    try:
        if args.dry_run:
            specs = trial_specs(PROTOCOLS[args.protocol], args.task, args.scene, args.methods, args.seeds)
            for s in specs:
                print(f"{s.scene} {s.method} seed {s.seed}")
            print(f"{len(specs)} trials")
            return 0
        outcomes, paths = run(
            args.protocol,
            args.task,
            args.scene,
            args.methods,
            args.seeds,
            args.profile,
            args.set,
            args.data_root,
            args.suite_dir,
            args.out,
            args.retry_failed,
            args.cached_only,
            until,
            args.from_records,
            rescore=args.rescore,
        )
    except StageError as exc:
        print(exc, file=sys.stderr)
        return 2
    print(Path(paths["md"]).read_text() if "md" in paths else dumps([o.status for o in outcomes]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
