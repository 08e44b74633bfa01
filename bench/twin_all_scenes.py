"""Table of the reconstructed twins' objects (twin_metrics) over every scene of DVC workspaces.

    python bench/twin_all_scenes.py WORKSPACE [WORKSPACE ...] [--out FILE] [--note TEXT]
        [--times LOG ...] [--commit SCENE=HASH ...] [--logs DIR] [--no-dvc-status]

Per scene (the scenes of each workspace's ``pipeline.yaml``; a scene is taken from the first
workspace that has a mesh for it) one row per object the scene's ``segment`` config names, movable
objects first, then targets: the figures of ``data/twin_metrics/<scene>/metrics.json`` (F-score at
5 mm against the true object surface, volumetric IoU, centroid error, settling displacement, twin
mass / true mass) and how the object was named (``data/twin/<scene>/metrics.json``: point or
critic, distance to the point). A scene whose chain stopped gets one row naming the first stage
of ``segment -> twin -> twin_metrics`` without a current output, with that stage's own message
from the runner's logs (``--logs``: ``DIR/<scene>.*.log``, the newest failing one).

An output counts as current when it exists and ``dvc status`` does not call its stage changed
(a failed ``segment`` leaves an older ``twin`` on disk whose dependencies are gone); with
``--no-dvc-status`` every existing output counts. ``commit`` is the ``commit=`` of the runner's
latest ``END <scene> ... stages=<a+b+...> ... commit=<hash>`` line whose stages include
``segment``, ``(out of date)`` where the mesh is current but ``dvc status`` calls segment, twin or
twin_metrics changed (their code moved after that commit) (``--times``; ``?`` for a line without it;
``--commit SCENE=HASH`` for a scene no runner log covers): the code the twin was built (or failed)
at; a scene without such a line or message is reported as not run.

The summary per task counts scenes, twins built, failures per stage, and the movable objects that
meet issue #6's targets (F@5mm >= 0.8, IoU >= 0.7 where defined, centroid <= 5 mm, settle <= 2 mm),
with medians. Prints Markdown and writes it to ``--out`` (``pwtf.io.write_text``).
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np

# The table helpers its sibling script already has (bench/ is on sys.path when run as a script).
from mesh_all_scenes import _cell, _json, _yaml

TARGETS = {"fscore_5mm": (">=", 0.8), "volume_iou": (">=", 0.7), "centroid_error_mm": ("<=", 5.0)}
TARGETS["settle_mm"] = ("<=", 2.0)
CHAIN = ["mesh", "segment", "twin", "twin_metrics"]
# (key in twin_metrics' objects, column header, format)
COLUMNS = [
    ("fscore_5mm", "F@5mm", "{:.2f}"),
    ("volume_iou", "IoU", "{:.2f}"),
    ("centroid_error_mm", "centroid mm", "{:.1f}"),
    ("settle_mm", "settle mm", "{:.1f}"),
    ("mass_ratio", "mass ratio", "{:.2f}"),
]


def task_of(scene: str) -> str:
    return scene.rsplit("_s", 1)[0] if re.search(r"_s\d+$", scene) else scene


def read_commits(logs: list[Path]) -> dict[str, tuple[str, int]]:
    """{scene: (commit, rc)} of the latest runner call per scene whose stages include segment."""
    out: dict[str, tuple[str, int]] = {}
    for log in logs:
        for line in Path(log).read_text().splitlines():
            m = re.match(r"END (\S+) rc=(\d+) wall=\d+s stages=(\S+)(?:.*?commit=(\w+))?", line)
            if m and "segment" in m.group(3).split("+"):
                out[m.group(1)] = (m.group(4) or "?", int(m.group(2)))
    return out


def dvc_changed(ws: Path, scenes: list[str]) -> set[str] | None:
    """Stages (``stage@scene``) that ``dvc status`` calls changed in the workspace, or None if it fails."""
    targets = [f"{st}@{s}" for s in scenes for st in CHAIN + ["twin_gt"]]
    try:
        res = subprocess.run(
            ["dvc", "status", "--json", *targets], cwd=ws, capture_output=True, text=True, timeout=600
        )
        data = json.loads(res.stdout or "{}")
    except (OSError, ValueError, subprocess.TimeoutExpired):
        return None
    return set(data) if res.returncode == 0 else None


def stage_message(log_dir: Path | None, scene: str, stage: str) -> str | None:
    """The ``[stage] ...`` line of the scene's newest runner log that ran ``stage`` and failed."""
    if log_dir is None:
        return None
    for log in sorted(Path(log_dir).glob(f"{scene}.*.log"), key=lambda p: -p.stat().st_mtime):
        text = log.read_text(errors="replace").replace("\r", "\n")
        if f"'{stage}@{scene}'" not in text or "ERROR: failed to reproduce" not in text:
            continue
        last = None
        for line in text.splitlines():
            if line.startswith(f"[{stage}]"):
                last = line.strip()
            elif line.startswith("ERROR: failed to reproduce") and last:
                return last
        return None
    return None


def scene_rows(ws: Path, scene: str, changed: set[str] | None, commits: dict, log_dir) -> dict:
    """The scene's state (first missing stage, message, commit) and one dict per named object."""
    d = ws / "data"

    def exists(stage: str) -> bool:
        out = d / stage / scene
        return out.is_dir() and any(out.iterdir())

    def current(stage: str) -> bool:
        return exists(stage) and (changed is None or f"{stage}@{scene}" not in changed)

    seg_cfg = _yaml(d / "config" / scene / "segment.yaml").get("segment", {})
    movable = list(seg_cfg.get("movable") or [])
    targets = [t for t in (seg_cfg.get("targets") or []) if t not in movable]
    r = {"scene": scene, "task": task_of(scene), "movable": movable, "targets": targets}
    r["commit"], r["rc"] = commits.get(scene, ("?", None))
    r["gt"] = current("twin_gt")
    r["missing"] = next((st for st in CHAIN if not current(st)), None)
    r["stale"] = r["missing"] is not None and exists(r["missing"])  # on disk, but dvc calls it changed
    if r["stale"] and r["missing"] != "mesh" and all(exists(st) for st in CHAIN):
        # built from the current mesh at an older commit (code moved since): shown, marked
        r["commit"], r["missing"], r["stale"] = f"{r['commit']} (out of date)", None, False
    r["message"] = stage_message(log_dir, scene, r["missing"]) if r["missing"] else None
    tm = _json(d / "twin_metrics" / scene / "metrics.json") if r["missing"] is None else None
    tw = _json(d / "twin" / scene / "metrics.json") if r["missing"] is None else None
    r["objects"] = []
    if tm is not None:
        for role, names in (("movable", movable), ("target", targets)):
            for n in names:
                o = dict((tm.get("objects") or {}).get(n) or {})
                o.update(name=n, role=role, found=n in (tm.get("objects") or {}))
                nm = ((tw or {}).get("naming") or {}).get(n) or {}
                o["naming"] = (
                    f"{nm.get('how', '?')} {100 * nm['distance_m']:.1f} cm"
                    if nm.get("distance_m") is not None
                    else nm.get("how")
                )
                r["objects"].append(o)
    return r


def meets(o: dict) -> dict[str, bool | None]:
    """Issue #6 target per metric for one object (None where the metric is undefined)."""
    out = {}
    for k, (op, t) in TARGETS.items():
        v = o.get(k)
        out[k] = None if v is None else (v >= t if op == ">=" else v <= t)
    return out


def scene_table(rows: list[dict]) -> str:
    head = ["scene", "commit", "object", "role", "naming"] + [c[1] for c in COLUMNS] + ["misses / failure"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        if r["missing"] is not None:
            ran = r["rc"] is not None or r["message"]
            why = f"**{r['missing']} failed**" if ran else f"{r['missing']} not run"
            if r["stale"]:
                why = f"{r['missing']} out of date (not rerun)"
            if r["message"]:
                why += f": `{r['message']}`"
            cells = [r["scene"], r["commit"], ", ".join(r["movable"] + r["targets"]), "–", "–"]
            lines.append("| " + " | ".join(cells + ["–"] * len(COLUMNS) + [why]) + " |")
            continue
        for o in r["objects"]:
            if not o["found"]:
                miss = "not in twin_metrics"
            else:
                m = meets(o)
                miss = ", ".join(k.split("_")[0] for k, ok in m.items() if ok is False) or "ok"
            cells = [r["scene"], r["commit"], o["name"], o["role"], o.get("naming") or "–"]
            cells += [_cell(o.get(k), f) for k, _, f in COLUMNS] + [miss]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def task_table(rows: list[dict]) -> str:
    head = [
        "task",
        "scenes (mesh)",
        "twins",
        "twin_gt",
        "failed at",
        "movable objects",
        "F>=0.8",
        "IoU>=0.7",
        "centroid<=5",
        "settle<=2",
        "all four",
        "median F@5mm",
        "median IoU",
        "median centroid mm",
        "median mass ratio",
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    groups = sorted({r["task"] for r in rows}) + ["*all*"]
    for task in groups:
        g = [r for r in rows if (r["task"] == task or task == "*all*") and r["missing"] != "mesh"]
        if not g:
            continue
        fails: dict[str, int] = {}
        for r in g:
            if r["missing"]:
                k = r["missing"] if (r["rc"] is not None or r["message"]) else "not run"
                k = f"{r['missing']} out of date" if r["stale"] else k
                fails[k] = fails.get(k, 0) + 1
        objs = [o for r in g for o in r["objects"] if o["role"] == "movable" and o["found"]]
        cells = [task, str(len(g)), str(sum(r["missing"] is None for r in g))]
        cells.append(str(sum(r["gt"] for r in g)))
        cells.append(", ".join(f"{k} {v}" for k, v in fails.items()) or "–")
        cells.append(str(len(objs)))
        ms = [meets(o) for o in objs]
        for k in TARGETS:
            defined = [m[k] for m in ms if m[k] is not None]
            cells.append(f"{sum(defined)}/{len(defined)}" if defined else "–")
        cells.append(f"{sum(all(v is not False for v in m.values()) for m in ms)}/{len(ms)}" if ms else "–")
        for k, fmt in (("fscore_5mm", "{:.2f}"), ("volume_iou", "{:.2f}"), ("centroid_error_mm", "{:.1f}")):
            vals = [o[k] for o in objs if o.get(k) is not None]
            cells.append(_cell(float(np.median(vals)) if vals else None, fmt))
        vals = [o["mass_ratio"] for o in objs if o.get("mass_ratio") is not None]
        cells.append(_cell(float(np.median(vals)) if vals else None, "{:.2f}"))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("workspaces", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, default=None, help="write the Markdown here")
    ap.add_argument("--note", default="", help="text put above the tables (date, machine, load, how)")
    ap.add_argument(
        "--times", nargs="*", type=Path, default=[], help="runner logs with END ... commit= lines"
    )
    ap.add_argument(
        "--commit",
        nargs="*",
        default=[],
        metavar="SCENE=HASH",
        help="the commit a scene's segment/twin ran at, where no runner log records it",
    )
    ap.add_argument("--logs", type=Path, default=None, help="folder of per-call dvc repro logs")
    ap.add_argument("--no-dvc-status", action="store_true", help="count every existing output as current")
    args = ap.parse_args(argv)
    commits = read_commits(args.times)
    commits.update({k: (v, 0) for k, v in (c.split("=", 1) for c in args.commit)})
    by_scene: dict[str, dict] = {}
    for ws in args.workspaces:
        scenes = _yaml(ws / "pipeline.yaml").get("scenes") or sorted(
            p.name for p in (ws / "data" / "mesh").glob("*")
        )
        changed = None if args.no_dvc_status else dvc_changed(ws, scenes)
        for s in scenes:
            r = scene_rows(ws, s, changed, commits, args.logs)
            r["dvc_status"] = changed is not None
            if s not in by_scene or (by_scene[s]["missing"] == "mesh" and r["missing"] != "mesh"):
                by_scene[s] = r
    rows = sorted(by_scene.values(), key=lambda r: (r["task"], r["scene"]))
    no_mesh = [r["scene"] for r in rows if r["missing"] == "mesh" and not r["stale"]]
    stale_mesh = [r["scene"] for r in rows if r["missing"] == "mesh" and r["stale"]]
    parts = [
        "# The reconstructed twin's objects on every synthetic scene (segment, twin, twin_metrics)",
        "",
        args.note.strip(),
        "",
        "Issue #6 targets (for the default profile; the `ci` rows are checked the same way): F-score "
        "at 5 mm >= 0.8 for every movable object, volumetric IoU >= 0.7 where defined, centroid error "
        "<= 5 mm, settling <= 2 mm. `naming`: how the object was named (the config's point, or the "
        "critic) and the candidate's distance from the point; `mass ratio`: twin mass / true mass; "
        "`misses`: the targets an object misses (targets are listed with the same figures but are "
        "not held to them). `commit`: the code the scene's segment/twin/twin_metrics call ran at.",
        "",
        "## Per task (movable objects)",
        "",
        task_table(rows),
        "",
        "## Per scene and object",
        "",
        scene_table([r for r in rows if r["missing"] != "mesh"]),
    ]
    if no_mesh:
        parts += ["", f"No mesh ({len(no_mesh)}): {', '.join(no_mesh)}."]
    if stale_mesh:
        parts += [
            "",
            f"Mesh out of date (on disk, but `dvc status` calls mesh changed: not rerun at the current "
            f"code or config; {len(stale_mesh)}): {', '.join(stale_mesh)}.",
        ]
    if not all(r["dvc_status"] for r in rows):
        parts += ["", "(`dvc status` was not consulted for some workspaces: existing outputs counted.)"]
    text = "\n".join(parts).replace("\n\n\n", "\n\n") + "\n"
    print(text)
    if args.out:
        from pwtf.io import write_text

        write_text(args.out, text, stage="bench")
    return 0


if __name__ == "__main__":
    sys.exit(main())
