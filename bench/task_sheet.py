"""A contact sheet of every task's seed-0 world and the scripted Franka's success counts.

    python bench/task_sheet.py [--out SHEET.png] [--seeds 5] [--work DIR] [--size 320]

For each registered task and each seed, builds the world of ``conf/scene/<task>_s<seed>.yaml``
(full-size textures, the scene configs' distractors), runs the task's scripted solution with the
simulated Franka (IK waypoints, nothing teleported: what ``tests/tasks`` check) and judges the end
state with the task's criterion. The sheet has one row per task: the seed-0 world's standard
'front' view (:func:`pwtf.twin.export_gt.standard_views`) before and after the scripted run.
Prints the success counts and writes them beside the sheet as ``<SHEET>.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import pybullet as p
import yaml
from tqdm import tqdm

ROOT = Path(__file__).resolve().parents[1]


def scene_config(task: str, seed: int):
    from pwtf.synth.scene import SceneConfig

    path = ROOT / "conf" / "scene" / f"{task}_s{seed}.yaml"
    if not path.is_file():
        return SceneConfig(task=task, seed=seed, distractors=seed % 2)
    data = yaml.safe_load(path.read_text())
    names = {f.name for f in dataclasses.fields(SceneConfig)}
    return SceneConfig(**{k: v for k, v in data.items() if k in names})


def front_view(lw, size: int) -> np.ndarray:
    from pwtf.synth.scan import render
    from pwtf.twin.export_gt import GtTwinConfig, standard_views

    view = next(v for v in standard_views(lw.world, GtTwinConfig(view_size=size)) if v.name == "front")
    return render(lw.client, np.asarray(view.K), np.asarray(view.c2w), view.width, view.height).rgb


def label(img: np.ndarray, text: str, colour=(255, 255, 255)) -> np.ndarray:
    img = img.copy()
    for thick, col in ((3, (0, 0, 0)), (1, colour)):
        cv2.putText(img, text, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, col, thick, cv2.LINE_AA)
    return img


def run(task: str, seed: int, work: Path, size: int, pictures: bool):
    from pwtf.synth import world as W
    from pwtf.synth.scene import generate_world
    from pwtf.tasks import get_task
    from pwtf.tasks.state import capture

    root = work / f"{task}_s{seed}"
    generate_world(scene_config(task, seed), root)
    cid = W.new_client()
    try:
        lw = W.build_world(root / "world.json", cid, robot=True)
        t = get_task(task)
        start = capture(lw)
        before = front_view(lw, size) if pictures else None
        errors = lw.robot.execute(t.scripted_solution(lw.world, start))
        end = capture(lw)
        ok = bool(t.success(end, lw.world.goal))
        after = front_view(lw, size) if pictures else None
        extra = {"move_error_max_m": float(max(errors, default=0.0))}
        if lw.breakables:
            extra["broken_at_step"] = lw.broken()
        lw.robot.close()
        return ok, before, after, extra
    finally:
        p.disconnect(cid)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=Path("/work/notes/contact_sheet.png"))
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--work", type=Path, default=None, help="folder for the worlds (default: a temp dir)")
    ap.add_argument("--size", type=int, default=320, help="front view width and height, pixels")
    ap.add_argument("--tasks", nargs="*", default=None)
    args = ap.parse_args(argv)
    from pwtf.io import atomic_path, write_json
    from pwtf.tasks import known_tasks

    tasks = args.tasks or sorted(known_tasks())
    rows, results = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        work = args.work or Path(tmp)
        jobs = [(t, s) for t in tasks for s in range(args.seeds)]
        for task, seed in tqdm(jobs, desc="scripted runs"):
            t0 = time.perf_counter()
            ok, before, after, extra = run(task, seed, work, args.size, pictures=seed == 0)
            results.setdefault(task, {"wins": [], "runs": []})
            results[task]["wins"].append(ok)
            results[task]["runs"].append(
                dict(seed=seed, success=ok, wall_s=time.perf_counter() - t0, **extra)
            )
            if seed == 0:
                verdict = "success" if ok else "FAIL"
                rows.append(
                    np.hstack(
                        [
                            label(before, f"{task} s0: start"),
                            label(
                                after, f"after script: {verdict}", (120, 255, 120) if ok else (255, 90, 90)
                            ),
                        ]
                    )
                )
    # Two tasks (four pictures) per sheet row.
    if len(rows) % 2:
        rows.append(np.full_like(rows[0], 255))
    sheet = np.vstack([np.hstack(rows[i : i + 2]) for i in range(0, len(rows), 2)])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(args.out, stage="bench") as tmp_png:  # same name (and suffix) as --out
        if not cv2.imwrite(str(tmp_png), cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR)):
            raise SystemExit(f"could not write {args.out}")
    summary = {t: {"successes": sum(r["wins"]), "seeds": len(r["wins"]), **r} for t, r in results.items()}
    write_json(args.out.with_suffix(".json"), summary, stage="bench")
    print("| task | scripted successes | per seed |\n|---|---|---|")
    for t, r in summary.items():
        print(f"| {t} | {r['successes']}/{r['seeds']} | {''.join('x' if w else '.' for w in r['wins'])} |")
    print(f"sheet: {args.out} ({sheet.shape[1]}x{sheet.shape[0]})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
