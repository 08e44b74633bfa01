"""Compact states (pwtf.sim.state, .json) against pybullet's .bullet states: size, restore time,
and how far rollouts from the two restores of one state end apart.

    .venv/bin/python bench/compact_state.py [--task lowest_tune] [--seed 0] [--candidates 6]
                                            [--out bench/results/compact_state.md]

The ground-truth twin of the task's layout is built in a temporary folder. The task's scripted
solution runs in it waypoint by waypoint (approach, grasp, carry, strike: states with the gripper
in contact and an object held); after each waypoint the state is saved both ways. From every state
``--candidates`` random actions (the planner's bounds, downward half the time, fingers as they are)
are simulated by four runners, each a twin loaded in its own client, as the planner's workers do:
``.bullet`` restores in order and in reverse order, compact restores in order and in reverse order.
Printed per state: bytes (.bullet, gzipped, compact), and for the rollouts the largest object
position difference (mm) and arm joint difference (mrad) between .bullet and compact restores and,
as the noise floor, between the two orders of the same kind (pybullet carries some contact state
across an in-memory restore, so a client's history can move a rollout's objects).
"""

from __future__ import annotations

import argparse
import gzip
import tempfile
import time
from pathlib import Path

import numpy as np


def _diff(a, b) -> tuple[float, float]:
    """(largest object position difference mm, largest arm joint difference mrad) over results."""
    mm, mrad = 0.0, 0.0
    for x, y in zip(a, b):
        for name, o in x.state.objects.items():
            d = np.linalg.norm(np.subtract(o.position, y.state.objects[name].position))
            mm = max(mm, 1000 * float(d))
        qa, qb = np.asarray(x.state.robot.joints), np.asarray(y.state.robot.joints)
        mrad = max(mrad, 1000 * float(np.abs(qa - qb).max()))
    return mm, mrad


def _candidates(rng, n: int, closed: bool) -> np.ndarray:
    from pwtf.sim.actions import ACTION_SCALE

    a = np.concatenate([rng.uniform(-1, 1, (n, 6)) * ACTION_SCALE, np.full((n, 1), float(closed))], axis=1)
    a[::2, 2] = -np.abs(a[::2, 2])  # half of them down, into what is below the gripper
    return a


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--task", default="lowest_tune")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--candidates", type=int, default=6)
    ap.add_argument("--out", default="")
    args = ap.parse_args(argv)

    from pwtf import schemas
    from pwtf.sim.pool import Runner, save_state_file
    from pwtf.tasks import get_task
    from pwtf.tasks.state import capture
    from pwtf.twin.fixtures import make_gt_twin
    from pwtf.twin.load import load

    rng = np.random.default_rng(0)
    rows, tot = [], {"bc": [0.0, 0.0], "bb": [0.0, 0.0], "cc": [0.0, 0.0]}
    t_restore = {"bullet": [], "compact": []}
    with tempfile.TemporaryDirectory(prefix="compact-state-") as tmp:
        tmp = Path(tmp)
        world_json, twin_json = make_gt_twin(args.task, args.seed, tmp / "twin")
        world = schemas.load(world_json, schemas.World, stage="bench")
        tw = load(twin_json)
        runners = {k: Runner(twin_json) for k in ("b1", "b2", "c1", "c2")}
        try:
            waypoints = get_task(args.task).scripted_solution(world, capture(tw.lw))
            for k, wp in enumerate([None, *waypoints]):
                if wp is not None:
                    tw.robot.execute([wp])
                bullet = save_state_file(tw, tmp / f"s{k:02d}.bullet")
                small = save_state_file(tw, tmp / f"s{k:02d}.json")
                raw = bullet.read_bytes()
                closed = tw.robot.gripper_width() < 0.07
                acts = _candidates(rng, args.candidates, closed)
                res = {}
                for name, runner in runners.items():
                    state = bullet if name[0] == "b" else small
                    order = acts if name[1] == "1" else acts[::-1]
                    t0 = time.perf_counter()
                    runner.use_state(state)
                    t_restore["bullet" if name[0] == "b" else "compact"].append(time.perf_counter() - t0)
                    out = runner.run(state, order)
                    res[name] = out if name[1] == "1" else out[::-1]
                bc = _diff(res["b1"], res["c1"])
                bb = _diff(res["b1"], res["b2"])
                cc = _diff(res["c1"], res["c2"])
                for key, v in (("bc", bc), ("bb", bb), ("cc", cc)):
                    tot[key] = [max(tot[key][0], v[0]), max(tot[key][1], v[1])]
                held = tw.robot.grasped()
                rows.append(
                    (
                        k,
                        wp.kind if wp is not None else "start",
                        tw.lw.names().get(held, "-") if held is not None else "-",
                        len(raw),
                        len(gzip.compress(raw, compresslevel=6)),
                        small.stat().st_size,
                        bc,
                        bb,
                        cc,
                    )
                )
            # A compact restore in a client that has just simulated other rollouts equals one in a
            # freshly loaded twin (the restore empties the contact caches).
            import shutil

            last = tmp / f"s{len(rows) - 1:02d}.json"
            again = shutil.copy(last, tmp / "again.json")  # a new file: the runner restores it anew
            fresh = Runner(twin_json)
            try:
                a = fresh.run(last, acts)
            finally:
                fresh.tw.close()
            b = runners["c1"].run(again, acts)
            fresh_equal = all(x.state.to_dict() == y.state.to_dict() for x, y in zip(a, b))
        finally:
            for r in runners.values():
                r.tw.close()
            tw.close()

    lines = [
        f"# Compact states vs .bullet states: {args.task}_s{args.seed}, ground-truth twin",
        "",
        f"Scripted solution, one state per waypoint ({len(rows)} states), {args.candidates} random candidates "
        "per state simulated from each restore (bench/compact_state.py). Differences: largest object "
        "position (mm) / arm joint (mrad) difference between the rollouts' end states.",
        "",
        "| state | waypoint | held | .bullet B | .bullet.gz B | compact B | bullet vs compact | bullet vs bullet (other order) | compact vs compact (other order) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for k, kind, held, nb, ngz, nc, bc, bb, cc in rows:
        lines.append(
            f"| {k} | {kind} | {held} | {nb} | {ngz} | {nc} | {bc[0]:.3f} / {bc[1]:.2f} | "
            f"{bb[0]:.3f} / {bb[1]:.2f} | {cc[0]:.3f} / {cc[1]:.2f} |"
        )
    lines += [
        "",
        f"Largest over all states: bullet vs compact {tot['bc'][0]:.3f} mm / {tot['bc'][1]:.2f} mrad; "
        f"bullet vs bullet {tot['bb'][0]:.3f} mm / {tot['bb'][1]:.2f} mrad; "
        f"compact vs compact {tot['cc'][0]:.3f} mm / {tot['cc'][1]:.2f} mrad.",
        f"Mean bytes per state: .bullet {np.mean([r[3] for r in rows]):.0f}, gzipped "
        f"{np.mean([r[4] for r in rows]):.0f}, compact {np.mean([r[5] for r in rows]):.0f}.",
        f"Restore of a new state file (runner.use_state): .bullet {1000 * np.median(t_restore['bullet']):.2f} ms, "
        f"compact {1000 * np.median(t_restore['compact']):.2f} ms (median).",
        f"Compact restore in a fresh twin equals one in a twin that simulated other rollouts first: {fresh_equal}.",
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        Path(args.out).write_text(text)


if __name__ == "__main__":
    main()
