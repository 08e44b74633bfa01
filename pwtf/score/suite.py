"""The success table over scenes x methods, from per-trial metrics.json files.

Each trial (one scored episode: one scene, one method, one planning seed) counts once: a failed
trial counts as a failure with its reason, and so does a trial whose metrics.json is missing or
unreadable (pass it in ``expected``) -- trials are never dropped. Per task and method the table
gives successes / trials with a 95% Wilson score interval.

Outputs (:func:`write_results`, default ``data/results/``, small files kept in git):
``success_table.json``, ``success_table.md``, ``success_by_task.png`` and ``index.html`` (the
table with links to each trial's report.html).

    python -m pwtf.score.suite data/score/*/metrics.json --out data/results
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path

from pwtf.io import atomic_path, dumps, write_text

COUNTED = ("scored", "error")
"""Trial statuses that count in the success table (an error is a failure, never dropped)."""

Z95 = 1.959963984540054
"""Standard normal quantile for a two-sided 95% interval."""


def wilson_interval(successes: int, trials: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion; (0, 1) when there are no trials."""
    if trials <= 0:
        return 0.0, 1.0
    if not 0 <= successes <= trials:
        raise ValueError(f"successes {successes} not in [0, {trials}]")
    n, ph = float(trials), successes / trials
    denom = 1.0 + z * z / n
    centre = (ph + z * z / (2 * n)) / denom
    half = z * math.sqrt(ph * (1 - ph) / n + z * z / (4 * n * n)) / denom
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == trials else min(1.0, centre + half)
    return lo, hi


@dataclass
class Trial:
    scene: str
    task: str
    method: str
    success: bool
    reason: str = ""
    twin_success: bool | None = None
    path: str = ""
    report: str = ""
    """Link to the trial's report.html (relative to the results folder), when there is one."""
    status: str = "scored"
    """'scored' (executed and judged), 'error' (the trial broke: a failure with its reason),
    'not_run' (a prerequisite is missing, e.g. no reconstructed twin) or 'not_applicable' (e.g.
    w/o views under the oracle). Only scored and error trials count in the table."""
    seed: int | None = None
    """Planning seed."""
    timings_s: dict = field(default_factory=dict)
    """Wall time per stage of this trial (world, plan, score, total), seconds."""

    @property
    def counted(self) -> bool:
        return self.status in COUNTED


@dataclass
class Row:
    task: str
    method: str
    successes: int
    trials: int
    rate: float
    ci_low: float
    ci_high: float
    scenes: list[str] = field(default_factory=list)
    failures: list[dict] = field(default_factory=list)
    """{'scene', 'reason'} of every failed trial."""
    twin_successes: int = 0
    not_counted: list[dict] = field(default_factory=list)
    """{'scene', 'seed', 'status', 'reason'} of trials not run or not applicable (not in the counts)."""


def task_of_scene(scene: str) -> str:
    """'press_spacebar_s3' -> 'press_spacebar' (the scene naming of conf/scene/)."""
    return re.sub(r"_s?\d+$", "", scene)


def read_trial(path, scene: str = "", task: str = "", method: str = "") -> Trial:
    """One trial from its metrics.json; a missing or unreadable file is a failed trial."""
    path = Path(path)
    scene = scene or path.parent.name
    try:
        m = json.loads(path.read_text())
        if not isinstance(m, dict) or not isinstance(m.get("success"), bool):
            raise ValueError("no boolean 'success'")
    except FileNotFoundError:
        return Trial(
            scene,
            task or task_of_scene(scene),
            method or "pwtf",
            False,
            "missing metrics.json (the trial did not finish)",
            None,
            str(path),
        )
    except (OSError, ValueError) as exc:
        return Trial(
            scene,
            task or task_of_scene(scene),
            method or "pwtf",
            False,
            f"unreadable metrics.json: {exc}",
            None,
            str(path),
        )
    scene = m.get("scene") or scene
    return Trial(
        scene=scene,
        task=m.get("task") or task or task_of_scene(scene),
        method=m.get("method") or method or "pwtf",
        success=bool(m["success"]),
        reason=str(m.get("reason", "")),
        twin_success=m.get("twin_success"),
        path=str(path),
    )


def collect(paths: Iterable, expected: Iterable = ()) -> list[Trial]:
    """Trials from metrics.json ``paths`` plus ``expected`` ones (counted as failures when missing)."""
    seen, out = set(), []
    for pth in list(paths) + list(expected):
        key = str(Path(pth).resolve())
        if key in seen:
            continue
        seen.add(key)
        out.append(read_trial(pth))
    return out


def success_table(trials: Iterable[Trial]) -> list[Row]:
    """One row per (task, method), sorted; plus an 'all' task row per method."""
    groups: dict[tuple[str, str], list[Trial]] = {}
    for t in trials:
        groups.setdefault((t.task, t.method), []).append(t)
        groups.setdefault(("all", t.method), []).append(t)
    rows = []
    for (task, method), all_ts in sorted(groups.items(), key=lambda kv: (kv[0][0] == "all", kv[0])):
        ts = [t for t in all_ts if t.counted]
        s, n = sum(t.success for t in ts), len(ts)
        lo, hi = wilson_interval(s, n)
        rows.append(
            Row(
                task,
                method,
                s,
                n,
                s / n if n else 0.0,
                lo,
                hi,
                sorted({t.scene for t in ts}),
                [{"scene": t.scene, "reason": t.reason} for t in ts if not t.success],
                sum(bool(t.twin_success) for t in ts),
                [
                    {"scene": t.scene, "seed": t.seed, "status": t.status, "reason": t.reason}
                    for t in all_ts
                    if not t.counted
                ],
            )
        )
    return rows


def _cell(r: Row | None) -> str:
    if r is None:
        return "–"
    if r.trials == 0:
        statuses = {f["status"] for f in r.not_counted}
        return "n/a" if statuses == {"not_applicable"} else "not run"
    return f"{r.successes}/{r.trials} ({100 * r.rate:.0f}%, {100 * r.ci_low:.0f}–{100 * r.ci_high:.0f}%)"


def markdown(rows: list[Row]) -> str:
    """Tasks down, methods across: 'successes/trials (rate, 95% CI)'."""
    methods = sorted({r.method for r in rows})
    tasks = [t for t in dict.fromkeys(r.task for r in rows)]
    cell = {(r.task, r.method): r for r in rows}
    lines = ["| task | " + " | ".join(methods) + " |", "|---|" + "---|" * len(methods)]
    for t in tasks:
        vals = [_cell(cell.get((t, m))) for m in methods]
        lines.append(f"| {'**all**' if t == 'all' else t} | " + " | ".join(vals) + " |")
    lines += ["", "Successes/trials in the ground-truth world, 95% Wilson interval in brackets.", ""]
    fails = [(r, f) for r in rows if r.task != "all" for f in r.failures]
    if fails:
        lines += ["Failures:", ""]
        lines += [f"- {r.method} / {f['scene']}: {f['reason'] or 'failed'}" for r, f in fails]
        lines.append("")
    skipped: dict[tuple[str, str], set[str]] = {}
    for r in rows:
        for f in r.not_counted if r.task != "all" else ():
            label = "not applicable" if f["status"] == "not_applicable" else "not run"
            why = f["reason"].replace(f["scene"], "<scene>")
            skipped.setdefault((r.method, f"{label}: {why}"), set()).add(
                f["scene"] if f.get("seed") is None else f"{f['scene']}/seed{f['seed']}"
            )
    if skipped:
        lines += ["Not counted (not run / not applicable):", ""]
        lines += [
            f"- {m} ({len(sc)} trial{'s' * (len(sc) > 1)}: {', '.join(sorted(sc))}): {why}"
            for (m, why), sc in sorted(skipped.items())
        ]
        lines.append("")
    return "\n".join(lines)


def bar_plot_png(rows: list[Row], path, title: str = "") -> Path:
    """Per-task bars (one per method) of the success rate with Wilson error bars."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    rows = [r for r in rows if r.task != "all" and r.trials > 0] or [r for r in rows if r.trials > 0] or rows
    tasks = list(dict.fromkeys(r.task for r in rows))
    methods = sorted({r.method for r in rows})
    cell = {(r.task, r.method): r for r in rows}
    width = 0.8 / max(len(methods), 1)
    fig, ax = plt.subplots(figsize=(max(4.0, 1.6 * len(tasks) + 1.5), 3.2), dpi=100)
    x = np.arange(len(tasks))
    for i, m in enumerate(methods):
        rs = [cell.get((t, m)) for t in tasks]
        rate = [r.rate if r else 0.0 for r in rs]
        lo = [r.rate - r.ci_low if r else 0.0 for r in rs]
        hi = [r.ci_high - r.rate if r else 0.0 for r in rs]
        pos = x - 0.4 + width * (i + 0.5)
        ax.bar(pos, rate, width, yerr=[lo, hi], capsize=3, label=m)
        for xp, r in zip(pos, rs):
            if r:
                ax.text(xp, 0.02, f"{r.successes}/{r.trials}", ha="center", va="bottom", fontsize=8)
    ax.set_xticks(x, tasks, rotation=15)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("success rate")
    if title:
        ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    with atomic_path(path, "score") as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return Path(path)


def stage_times(trials: Iterable[Trial]) -> dict[str, dict[str, float]]:
    """Mean wall time per stage (and trial count) per method, over trials that ran."""
    acc: dict[str, dict[str, list[float]]] = {}
    for t in trials:
        for stage, v in (t.timings_s or {}).items():
            if isinstance(v, (int, float)):
                acc.setdefault(t.method, {}).setdefault(stage, []).append(float(v))
    return {
        m: {**{k: round(sum(v) / len(v), 2) for k, v in st.items()}, "trials": max(map(len, st.values()))}
        for m, st in sorted(acc.items())
    }


def _times_md(times: dict[str, dict[str, float]]) -> str:
    if not times:
        return ""
    stages = list(dict.fromkeys(k for st in times.values() for k in st if k != "trials"))
    lines = [
        "## Time per stage (mean seconds per trial)",
        "",
        "| method | trials | " + " | ".join(stages) + " |",
        "|---|---|" + "---|" * len(stages),
    ]
    for m, st in times.items():
        lines.append(f"| {m} | {st['trials']} | " + " | ".join(f"{st.get(k, 0):.1f}" for k in stages) + " |")
    return "\n".join(lines) + "\n"


def _meta_md(meta: dict) -> str:
    if not meta:
        return ""
    lines = []
    for k, v in meta.items():
        if isinstance(v, (dict, list)):
            v = json.dumps(v, sort_keys=True)
        lines.append(f"- **{k}**: {v}")
    return "\n".join(lines) + "\n\n"


def write_results(
    trials: list[Trial], out_dir="data/results", meta: dict | None = None, data_root=None
) -> dict[str, Path]:
    """success_table.json, success_table.md, success_by_task.png and index.html in ``out_dir``.

    ``meta`` (protocol, settings, ...) is recorded at the top of the JSON and the Markdown. With
    ``data_root`` (where the reconstruction stages wrote their metrics), tasks the reconstructed
    twin loses against the ground-truth twin get the stage to blame (:mod:`pwtf.score.blame`)."""
    from pwtf.score import blame

    out_dir = Path(out_dir)
    rows = success_table(trials)
    times = stage_times(trials)
    gaps = blame.reconstruction_gaps(trials, data_root) if data_root is not None else []
    data = {
        "schema": "pwtf.success_table",
        "version": 1,
        **(meta or {}),
        "confidence": 0.95,
        "interval": "wilson",
        "rows": [asdict(r) for r in rows],
        "stage_times_s": times,
        "reconstruction_gaps": blame.to_json(gaps),
        "trials": [asdict(t) for t in trials],
    }
    md = "# Success rates\n\n" + _meta_md(meta or {}) + markdown(rows) + "\n" + _times_md(times)
    if gaps:
        md += "\n" + blame.markdown(gaps)
    out = {
        "json": write_text(out_dir / "success_table.json", dumps(data), "score"),
        "md": write_text(out_dir / "success_table.md", md, "score"),
    }
    if any(t.counted for t in trials):
        title = ""
        if meta and meta.get("protocol"):
            ps = meta.get("plan_settings") or {}
            title = (
                f"protocol {meta['protocol']}, profile {meta.get('profile', '')}: "
                f"{ps.get('max_steps', '?')} steps, CEM {ps.get('cem_samples', '?')} x "
                f"{ps.get('cem_iterations', '?')}; 95% Wilson intervals"
            )
        out["png"] = bar_plot_png(rows, out_dir / "success_by_task.png", title)
    out["html"] = write_index_page(trials, out_dir, out.get("png"))
    return out


def write_index_page(trials: list[Trial], out_dir, plot_png=None) -> Path:
    """``out_dir``/index.html: the table, the plot and links to the trials' report.html files."""
    import os

    from pwtf.score.report import write_index

    out_dir = Path(out_dir)
    checkout = _checkout_root(out_dir.resolve())
    for t in trials:
        rep = Path(t.path).parent / "report.html" if t.path else None
        if rep is None or not rep.is_file():
            continue
        rep = rep.resolve()
        # An index inside a git checkout (data/results/ is committed) links only to reports in
        # that checkout: a link into a scratch folder would be dead in every other clone.
        if checkout is not None and not rep.is_relative_to(checkout):
            continue
        t.report = os.path.relpath(rep, out_dir.resolve())
    return write_index(trials, out_dir / "index.html", None, plot_png)


def _checkout_root(path: Path) -> Path | None:
    """The nearest folder at or above ``path`` that holds a ``.git``; None outside a checkout."""
    for p in (path, *path.parents):
        if (p / ".git").exists():
            return p
    return None


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m pwtf.score.suite", description=__doc__.split("\n")[0])
    ap.add_argument("metrics", nargs="*", help="per-trial metrics.json files")
    ap.add_argument("--expected", nargs="*", default=[], help="metrics.json paths that must exist")
    ap.add_argument("--out", default="data/results")
    args = ap.parse_args(argv)
    out = write_results(collect(args.metrics, args.expected), args.out)
    print("\n".join(str(v) for v in out.values()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
