"""Which stage of the reconstruction a lost trial is to blame on.

Issue 8 asks, for a task where the reconstructed twin (method ``full``) succeeds more than ten
points less often than the twin exported from ground truth (``gt_twin``), which stage is to blame.
Both methods plan with the same critic and seeds, so a trial ``full`` loses and ``gt_twin`` wins on
the same scene and seed is a loss caused by the reconstruction. For each such trial the stages'
own metrics (``<data_root>/<stage>/<scene>/metrics.json``) are checked against the targets of
their issues, in pipeline order; the first stage that misses is blamed:

- **poses**: median camera-centre error and rotation error (issue 4: 3 mm, 0.3 deg);
- **mesh**: chamfer distance of the scene mesh (issue 5: 5 mm) -- the splats reach the oracle
  critic only through the mesh (it does not look at pictures), so a blurry splat whose mesh is
  still accurate is not blamed;
- **segmentation**: F-score at 5 mm and centroid error of each object the twin built, and
  whether every object was found (issue 6: F >= 0.8, centroid <= 5 mm);
- **physics**: the plan succeeded in the twin but not in the ground-truth world (the estimated
  masses and frictions, or the simulated grasp, did not carry over) -- checked last, because
  a twin with the wrong geometry can also succeed in the wrong place;
- **planning**: every stage met its target and the twin itself did not succeed (the planner lost
  in a good twin, or the targets are too loose to catch what went wrong).

The checks are floors a user would look at first, not a causal proof: the table lists every
metric that missed, not only the first.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

GAP = 0.10
"""A task is examined when ``gt_twin``'s success rate exceeds ``full``'s by more than this."""

STAGES = ("poses", "mesh", "segmentation", "physics", "planning")


@dataclass
class Check:
    stage: str
    metric: str
    value: float | None
    """None: the metric (or its metrics.json) is missing, which counts as a miss."""
    limit: float
    higher_is_better: bool

    @property
    def ok(self) -> bool:
        if self.value is None:
            return False
        return self.value >= self.limit if self.higher_is_better else self.value <= self.limit

    def describe(self) -> str:
        op = ">=" if self.higher_is_better else "<="
        val = "missing" if self.value is None else f"{self.value:.3g}"
        return f"{self.metric} {val} (target {op} {self.limit:g})"


@dataclass
class Blame:
    scene: str
    seed: int | None
    stage: str
    """First stage (pipeline order) that missed, 'physics' or 'planning'; see the module doc."""
    misses: list[str] = field(default_factory=list)
    """Every check that missed, as text."""
    twin_success: bool | None = None
    """Did ``full`` succeed in its own (reconstructed) twin?"""


@dataclass
class TaskGap:
    task: str
    full: str
    """successes/trials of ``full`` over the paired trials."""
    gt_twin: str
    gap: float
    """gt_twin rate minus full rate, over trials both methods ran (same scene and seed)."""
    blamed: dict[str, int] = field(default_factory=dict)
    """Stage -> number of lost trials blamed on it."""
    trials: list[Blame] = field(default_factory=list)


def _read(path: Path) -> dict | None:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def stage_checks(scene: str, data_root) -> list[Check]:
    """The reconstruction's checks for ``scene`` in pipeline order (missing metrics are misses)."""
    root = Path(data_root)
    poses = _read(root / "poses" / scene / "metrics.json") or {}
    mesh = _read(root / "mesh" / scene / "metrics.json") or {}
    twin = _read(root / "twin_metrics" / scene / "metrics.json") or {}
    checks = [
        Check("poses", "poses.center_error_mm_median", poses.get("center_error_mm_median"), 3.0, False),
        Check("poses", "poses.rotation_error_deg_median", poses.get("rotation_error_deg_median"), 0.3, False),
        Check("mesh", "mesh.chamfer_mm", mesh.get("chamfer_mm"), 5.0, False),
    ]
    objects = twin.get("objects") or {}
    if not objects:
        checks.append(Check("segmentation", "twin_metrics.objects", None, 1, True))
    for name, m in sorted(objects.items()):
        # A flat object (a spill) has no closed solid: its segmented surface is what the twin has.
        key = "fscore_5mm_segmented_surface" if m.get("flat") else "fscore_5mm"
        checks.append(Check("segmentation", f"{name}.{key}", m.get(key), 0.8, True))
        checks.append(
            Check("segmentation", f"{name}.centroid_error_mm", m.get("centroid_error_mm"), 5.0, False)
        )
    for name in twin.get("missing", []) or []:
        checks.append(Check("segmentation", f"{name} found", None, 1, True))
    return checks


def blame_trial(scene: str, seed, twin_success: bool | None, data_root) -> Blame:
    """The stage to blame for a trial ``full`` lost and ``gt_twin`` won (see the module doc)."""
    checks = stage_checks(scene, data_root)
    misses = [c for c in checks if not c.ok]
    if misses:
        stage = misses[0].stage
    elif twin_success:
        stage = "physics"
    else:
        stage = "planning"
    text = [c.describe() for c in misses]
    if twin_success and stage != "physics":
        text.append("succeeded in the twin, not in the ground-truth world")
    return Blame(scene, seed, stage, text, twin_success)


def reconstruction_gaps(trials: Iterable, data_root, gap: float = GAP) -> list[TaskGap]:
    """Per task, ``full`` against ``gt_twin`` on the (scene, seed) pairs both ran; where the gap
    exceeds ``gap``, the lost trials with their blamed stage. ``trials`` are
    :class:`pwtf.score.suite.Trial` rows (only counted ones are used)."""
    by_key: dict[tuple[str, int | None, str], object] = {}
    for t in trials:
        if t.counted and t.method in ("full", "gt_twin"):
            by_key[(t.scene, t.seed, t.method)] = t
    tasks: dict[str, list[tuple[object, object]]] = {}
    for (scene, seed, method), t in sorted(
        by_key.items(), key=lambda kv: (kv[0][0], kv[0][1] or 0, kv[0][2])
    ):
        if method == "full" and (scene, seed, "gt_twin") in by_key:
            tasks.setdefault(t.task, []).append((t, by_key[(scene, seed, "gt_twin")]))
    out = []
    for task, pairs in sorted(tasks.items()):
        n = len(pairs)
        nf = sum(f.success for f, _ in pairs)
        ng = sum(g.success for _, g in pairs)
        row = TaskGap(task, f"{nf}/{n}", f"{ng}/{n}", round((ng - nf) / n, 3))
        if row.gap > gap:
            for f, g in pairs:
                if g.success and not f.success:
                    b = blame_trial(f.scene, f.seed, f.twin_success, data_root)
                    row.trials.append(b)
                    row.blamed[b.stage] = row.blamed.get(b.stage, 0) + 1
        out.append(row)
    return out


def markdown(gaps: Sequence[TaskGap]) -> str:
    if not gaps:
        return ""
    lines = [
        "## Where reconstruction costs (full vs gt_twin, same scenes and seeds)",
        "",
        f"Tasks where the ground-truth twin wins more than {GAP:.0%} more often: each trial lost "
        "only with the reconstructed twin, blamed on the first stage that missed its target "
        "(`pwtf/score/blame.py`).",
        "",
        "| task | full | gt_twin | gap | blamed |",
        "|---|---|---|---|---|",
    ]
    for g in gaps:
        blamed = ", ".join(
            f"{s} {n}" for s, n in sorted(g.blamed.items(), key=lambda kv: STAGES.index(kv[0]))
        )
        lines.append(f"| {g.task} | {g.full} | {g.gt_twin} | {g.gap:+.2f} | {blamed or '–'} |")
    details = [b for g in gaps for b in g.trials]
    if details:
        lines += ["", "| scene | seed | blamed | what missed |", "|---|---|---|---|"]
        for b in details:
            lines.append(f"| {b.scene} | {b.seed} | {b.stage} | {'; '.join(b.misses) or '–'} |")
    return "\n".join(lines) + "\n"


def to_json(gaps: Sequence[TaskGap]) -> list[dict]:
    return [asdict(g) for g in gaps]
