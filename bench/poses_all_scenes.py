"""Table of the poses stage's metrics over every scene of one or more DVC workspaces.

    python bench/poses_all_scenes.py WORKSPACE [WORKSPACE ...] [--out FILE] [--note TEXT]
        [--times LOG ...]

Reads ``data/poses/<scene>/metrics.json`` of each workspace (the scenes listed in its
``pipeline.yaml``; a scene is taken from the first workspace that has its metrics, and one that
none has is reported as missing), and the profile (``pipeline.yaml``) and the resolution,
frame and keyframe counts from ``data/config/<scene>/{scan,poses}.yaml``. Each scene is checked
against the issue's targets for the default synthetic scenes: every keyframe registered, median
centre error <= 3 mm, median rotation error <= 0.3 deg, |scale error| <= 0.5 %. Prints the table
as Markdown (one row per scene, then min / median / max per column, then the failures) and
writes it to ``--out``. ``--times`` reads the runner logs' ``END <scene> rc=<rc> wall=<s>s``
lines for the wall time of the whole ``dvc repro poses@<scene>`` (config + scan + poses).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

import numpy as np
import yaml

TARGETS = {"center_mm_median": 3.0, "rotation_deg_median": 0.3, "scale_pct_abs": 0.5}

# (key in a row, column header, format)
COLUMNS = [
    ("reg", "registered", None),
    ("reproj", "reproj px", "{:.2f}"),
    ("align", "align resid mm", "{:.2f}"),
    ("scale", "scale err %", "{:+.3f}"),
    ("c_med", "centre med mm", "{:.2f}"),
    ("c_max", "centre max mm", "{:.2f}"),
    ("r_med", "rot med deg", "{:.3f}"),
    ("focal", "focal err %", "{:+.3f}"),
    ("t_poses", "poses s", "{:.0f}"),
    ("t_repro", "repro s", "{:.0f}"),
]


def _yaml(path: Path) -> dict:
    return yaml.safe_load(path.read_text()) if path.is_file() else {}


def read_times(logs: list[Path]) -> dict[str, tuple[int, float]]:
    """{scene: (rc, wall seconds)} from runner logs (the last END line of a scene wins)."""
    out = {}
    for log in logs:
        for line in Path(log).read_text().splitlines():
            m = re.match(r"END (\S+) rc=(\d+) wall=(\d+)s", line)
            if m:
                out[m.group(1)] = (int(m.group(2)), float(m.group(3)))
    return out


def _num(v, fmt: str) -> str:
    return "missing" if v is None else format(v, fmt)


def scene_row(ws: Path, scene: str, times: dict) -> dict:
    """One scene's figures and its failures against the targets."""
    scan = _yaml(ws / "data" / "config" / scene / "scan.yaml").get("scan", {})
    poses = _yaml(ws / "data" / "config" / scene / "poses.yaml").get("poses", {})
    row = {
        "scene": scene,
        "setup": (
            f"{scan.get('width', '?')}x{scan.get('height', '?')}, {scan.get('frames', '?')} fr, "
            f"{poses.get('keyframes', {}).get('num', '?')} kf"
            + ("" if scan.get("artefacts", True) else ", no artefacts")
        ),
        "fail": [],
    }
    rc, wall = times.get(scene, (None, None))
    row["t_repro"] = wall
    path = ws / "data" / "poses" / scene / "metrics.json"
    if not path.is_file():
        row["fail"].append(f"no metrics.json (dvc repro rc={rc})" if rc else "not run (no metrics.json)")
        return row
    m = json.loads(path.read_text())
    row.update(
        reg=f"{m['registered']}/{m['total']}",
        n_reg=m["registered"],
        n_total=m["total"],
        reproj=m.get("reprojection_error_px"),
        align=m.get("alignment_residual_mm"),
        scale=m.get("scale_error_pct"),
        c_med=m.get("center_error_mm_median"),
        c_max=m.get("center_error_mm_max"),
        r_med=m.get("rotation_error_deg_median"),
        focal=m.get("focal_error_pct"),
        t_poses=m.get("timings_s", {}).get("total"),
        dropped=[d["file"] for d in m.get("dropped_cameras", [])],
        matcher=m.get("matcher"),
    )
    if rc:
        row["fail"].append(f"dvc repro rc={rc} (metrics are from an earlier run)")
    if m["registered"] < m["total"]:
        row["fail"].append(f"registered {m['registered']}/{m['total']}")
    if row["c_med"] is None or row["c_med"] > TARGETS["center_mm_median"]:
        row["fail"].append(f"centre median {_num(row['c_med'], '.2f')} mm")
    if row["r_med"] is None or row["r_med"] > TARGETS["rotation_deg_median"]:
        row["fail"].append(f"rotation median {_num(row['r_med'], '.3f')} deg")
    if row["scale"] is None or abs(row["scale"]) > TARGETS["scale_pct_abs"]:
        row["fail"].append(f"scale error {_num(row['scale'], '+.3f')} %")
    return row


def _cell(v, fmt) -> str:
    if v is None:
        return "–"
    return fmt.format(v) if fmt else str(v)


def table(rows: list[dict]) -> str:
    head = ["scene", "setup"] + [c[1] for c in COLUMNS] + ["targets"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [r["scene"], r["setup"]] + [_cell(r.get(k), f) for k, _, f in COLUMNS]
        cells.append("ok" if not r["fail"] else "**" + "; ".join(r["fail"]) + "**")
        lines.append("| " + " | ".join(cells) + " |")
    # min / median / max of the numeric columns per profile (registered: as a fraction)
    for profile in sorted({r["profile"] for r in rows}):
        group = [r for r in rows if r["profile"] == profile and "n_reg" in r]
        if not group:
            continue
        for name, fn in (("min", np.min), ("median", np.median), ("max", np.max)):
            cells = [f"*{profile} {name}*", f"{len(group)} scenes"]
            for k, _, f in COLUMNS:
                if k == "reg":
                    vals = [r["n_reg"] / r["n_total"] for r in group]
                    cells.append(f"{100 * fn(vals):.0f} %")
                    continue
                vals = [r[k] for r in group if r.get(k) is not None]
                cells.append(_cell(float(fn(vals)) if vals else None, f))
            n_ok = sum(not r["fail"] for r in group)
            cells.append(f"{n_ok}/{len(group)} ok" if name == "min" else "")
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("workspaces", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, default=None, help="write the Markdown here")
    ap.add_argument("--note", default="", help="text put above the table (date, machine, load)")
    ap.add_argument("--times", nargs="*", type=Path, default=[], help="runner logs with END lines")
    args = ap.parse_args(argv)
    times = read_times(args.times)
    by_scene: dict[str, dict] = {}  # a scene's row from the first workspace that has its metrics
    for ws in args.workspaces:
        pipe = _yaml(ws / "pipeline.yaml")
        scenes = pipe.get("scenes") or sorted(p.name for p in (ws / "data" / "poses").glob("*"))
        for s in scenes:
            row = scene_row(ws, s, times)
            row["profile"] = pipe.get("profile", "?")
            row["setup"] = f"{row['profile']}: {row['setup']}"
            if s not in by_scene or ("n_reg" in row and "n_reg" not in by_scene[s]):
                by_scene[s] = row
    rows = list(by_scene.values())
    rows.sort(key=lambda r: (r["scene"].rsplit("_s", 1)[-1] != "0", r["scene"]))
    fails = [r for r in rows if r["fail"]]
    profiles = sorted({r["setup"] for r in rows})
    parts = [
        "# poses stage on every synthetic scene",
        "",
        args.note.strip(),
        "",
        "Profiles: " + "; ".join(profiles) + ". Targets (issue #4, for the default 640x480 scenes with "
        "camera artefacts): every keyframe registered, median centre error <= 3 mm, median rotation "
        "<= 0.3 deg, |scale error| <= 0.5 %. Errors are after the stage's own chessboard alignment, "
        "with no extra fit to ground truth. `poses s`: the stage's own total time; `repro s`: the "
        "whole `dvc repro poses@<scene>` (config + scan + poses).",
        "",
        table(rows),
        "",
        f"Scenes meeting every target: {len(rows) - len(fails)} of {len(rows)}.",
    ]
    if fails:
        parts += ["", "Failures:"] + [f"- {r['scene']}: {'; '.join(r['fail'])}" for r in fails]
    dropped = [f"{r['scene']}: {', '.join(r['dropped'])}" for r in rows if r.get("dropped")]
    if dropped:
        parts += ["", "Cameras dropped as outliers (counted as not registered):"] + [
            f"- {d}" for d in dropped
        ]
    exh = [r["scene"] for r in rows if r.get("matcher") == "exhaustive"]
    if exh:
        parts += ["", f"Exhaustive-matching fallback used: {', '.join(exh)}."]
    text = "\n".join(parts).replace("\n\n\n", "\n\n") + "\n"
    print(text)
    if args.out:
        from pwtf.io import write_text

        write_text(args.out, text, stage="bench")
    return 1 if fails else 0


if __name__ == "__main__":
    sys.exit(main())
