"""Table of the plan and score stages' outputs over every scene of DVC workspaces.

    python bench/episodes_all_scenes.py WORKSPACE [WORKSPACE ...] [--method full] [--out FILE]
        [--note TEXT] [--times LOG ...]

For each scene of each workspace's ``pipeline.yaml`` (a scene is taken from the first workspace
that has its episode), reads ``data/episodes/<scene>/<method>/episode.json`` (the plan stage) and
``data/score/<scene>/<method>/metrics.json`` (the score stage) and checks that the episode is
*complete*: an episode record with at least one step, ``actions.json``, ``trajectory.json`` (the
joint trajectory a real arm is sent), the trajectory video and at least one prompt grid, and a
score. Columns: steps executed, the planner's wall time (``wall_time_s``) and per step, the
episode folder's size (issue #7 asks for under ~50 MB), success in the twin and in the
ground-truth world, final progress, the future-fidelity PSNR / mask IoU (issue #8 item 2), and the
failure reason. ``--times`` reads runner logs' ``END <scene> rc=.. wall=..s ... commit=..`` lines
for the exit status of each scene's ``dvc repro`` and the commit it ran at.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

import yaml

REQUIRED = ("episode.json", "actions.json", "trajectory.json", "trajectory.mp4")


def _read(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def folder_mb(path: Path) -> float:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file()) / 2**20


def episode_row(ws: Path, scene: str, method: str) -> dict | None:
    ep_dir = ws / "data" / "episodes" / scene / method
    ep = _read(ep_dir / "episode.json")
    if ep is None:
        return None
    score = _read(ws / "data" / "score" / scene / method / "metrics.json") or {}
    grids = list((ep_dir / "prompts").rglob("*.png")) if (ep_dir / "prompts").is_dir() else []
    missing = [f for f in REQUIRED if not (ep_dir / f).is_file()]
    if not grids:
        missing.append("prompt grids")
    if not ep.get("steps"):
        missing.append("steps")
    if not score:
        missing.append("score")
    steps = len(ep.get("steps", []))
    wall = float(ep.get("wall_time_s") or 0.0)
    fid = score.get("fidelity") or {}
    return {
        "scene": scene,
        "workspace": str(ws),
        "task": score.get("task") or scene.rsplit("_s", 1)[0],
        "critic": ep.get("critic"),
        "steps": steps,
        "wall": wall,
        "per_step": wall / steps if steps else None,
        "mb": folder_mb(ep_dir),
        "grids": len(grids),
        "twin_ok": ep.get("success_in_twin"),
        "gt_ok": score.get("success"),
        "twin_exec_ok": score.get("twin_success"),
        "progress": score.get("final_progress"),
        "psnr": fid.get("psnr_mean"),
        "iou": fid.get("iou_mean"),
        "reason": score.get("reason") or "",
        "missing": missing,
    }


def runner_times(logs: list[Path]) -> dict[str, dict]:
    out: dict[str, dict] = {}
    pat = re.compile(r"^END (\S+) rc=(-?\d+) wall=(\d+)s(?: stages=(\S+))?.*?commit=(\S+)")
    for log in logs:
        for line in Path(log).read_text().splitlines():
            m = pat.match(line)
            if m:
                out[m.group(1)] = {
                    "rc": int(m.group(2)),
                    "wall": int(m.group(3)),
                    "stages": m.group(4) or "",
                    "commit": m.group(5),
                }
    return out


def _fmt(v, spec="{:.2f}"):
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    return spec.format(v)


def table(workspaces: list[Path], method: str, times: dict[str, dict]) -> tuple[str, dict]:
    scenes: list[str] = []
    for ws in workspaces:
        for s in yaml.safe_load((ws / "pipeline.yaml").read_text()).get("scenes", []):
            if s not in scenes:
                scenes.append(s)
    rows, absent = [], []
    for s in sorted(scenes):
        row = next((r for ws in workspaces if (r := episode_row(ws, s, method))), None)
        (rows.append(row) if row else absent.append(s))
    head = (
        "| scene | repro rc | commit | steps | plan wall s | s/step | episode MB | grids "
        "| twin success | GT success | final progress | fidelity PSNR dB | fidelity IoU | complete | reason |"
    )
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        t = times.get(r["scene"], {})
        done = "yes" if not r["missing"] else "missing " + ", ".join(r["missing"])
        reason = "" if r["gt_ok"] else r["reason"].replace("|", "/")[:140]
        lines.append(
            f"| {r['scene']} | {t.get('rc', '–')} | {t.get('commit', '–')} | {r['steps']} "
            f"| {_fmt(r['wall'], '{:.0f}')} | {_fmt(r['per_step'], '{:.1f}')} | {_fmt(r['mb'], '{:.1f}')} "
            f"| {r['grids']} | {_fmt(r['twin_ok'])} | {_fmt(r['gt_ok'])} | {_fmt(r['progress'])} "
            f"| {_fmt(r['psnr'], '{:.1f}')} | {_fmt(r['iou'])} | {done} | {reason} |"
        )
    complete = [r for r in rows if not r["missing"]]
    summary = {
        "scenes": len(scenes),
        "episodes": len(rows),
        "complete": len(complete),
        "gt_success": sum(bool(r["gt_ok"]) for r in rows),
        "twin_success": sum(bool(r["twin_ok"]) for r in rows),
        "max_mb": max((r["mb"] for r in rows), default=0.0),
        "absent": absent,
    }
    per_task: dict[str, list[dict]] = {}
    for r in rows:
        per_task.setdefault(r["task"], []).append(r)
    lines += [
        "",
        "| task | episodes | complete | twin success | GT success | median s/step |",
        "|---|---|---|---|---|---|",
    ]
    for task, rs in sorted(per_task.items()):
        ps = sorted(r["per_step"] for r in rs if r["per_step"] is not None)
        med = ps[len(ps) // 2] if ps else None
        lines.append(
            f"| {task} | {len(rs)} | {sum(not r['missing'] for r in rs)} "
            f"| {sum(bool(r['twin_ok']) for r in rs)}/{len(rs)} | {sum(bool(r['gt_ok']) for r in rs)}/{len(rs)} "
            f"| {_fmt(med, '{:.1f}')} |"
        )
    lines += [
        "",
        f"Episodes: {summary['episodes']} of {summary['scenes']} scenes, complete {summary['complete']}; "
        f"success in the twin {summary['twin_success']}, in the ground-truth world {summary['gt_success']}; "
        f"largest episode folder {summary['max_mb']:.1f} MB.",
    ]
    if absent:
        why = []
        for s in absent:
            t = times.get(s)
            tried = t and any(k in t["stages"] for k in ("plan", "score"))
            why.append(f"{s} (plan/score repro rc={t['rc']})" if tried else s)
        lines.append(f"No episode ({len(absent)}): " + ", ".join(why) + ".")
    return "\n".join(lines) + "\n", summary


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("workspaces", nargs="+", type=Path)
    ap.add_argument("--method", default="full")
    ap.add_argument("--out", type=Path)
    ap.add_argument("--note", default="")
    ap.add_argument("--times", nargs="*", type=Path, default=[])
    args = ap.parse_args(argv)
    text, _ = table(args.workspaces, args.method, runner_times(args.times))
    title = f"# Planning episodes ({args.method}) and their scores on every scene\n\n"
    text = title + (args.note.strip() + "\n\n" if args.note else "") + text
    print(text)
    if args.out:
        args.out.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
