"""Planner throughput: rollouts/s per process, pool speed-up, time per phase, oracle vs random.

    .venv/bin/python bench/plan.py [--task press_spacebar] [--rollouts 60] [--workers 2]

Builds a ground-truth world and twin in a temporary folder, then times the same candidate actions
(uniform inside the action bounds) serially and in a worker pool, without and with TinyRenderer
futures, and one small CEM per critic. Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np


def _actions(n: int, seed: int = 0) -> np.ndarray:
    from pwtf.sim.actions import ACTION_SCALE

    rng = np.random.default_rng(seed)
    return np.concatenate([rng.uniform(-1, 1, (n, 6)) * ACTION_SCALE, rng.uniform(0, 1, (n, 1))], axis=1)


def _phases(results) -> dict[str, float]:
    keys = ("ik", "step", "capture", "render")
    return {k: 1000 * float(np.mean([r.timings_s.get(k, 0.0) for r in results])) for k in keys}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--task", default="press_spacebar")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rollouts", type=int, default=60)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--render-size", type=int, default=128)
    args = ap.parse_args()

    from pwtf import schemas
    from pwtf.plan.cem import cem, small_preset
    from pwtf.plan.mpc import oracle_score_fn, role_name_map
    from pwtf.schemas import Twin, World
    from pwtf.sim.pool import make_runner, results_equal
    from pwtf.tasks import get_task
    from pwtf.twin.fixtures import make_gt_twin
    from pwtf.vlm import OracleCritic, RandomCritic

    out: dict = {"task": args.task, "rollouts": args.rollouts, "cpus": os.cpu_count()}
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        world_json, twin_json = make_gt_twin(args.task, args.seed, Path(tmp))
        out["build_world_and_twin_s"] = time.perf_counter() - t0
        A = _actions(args.rollouts)
        with make_runner(twin_json, 0) as serial:
            view = serial.runner.tw.twin.views[0]
            serial.run(None, A[:2])  # warm-up
            t0 = time.perf_counter()
            rs = serial.run(None, A)
            dt = time.perf_counter() - t0
            out["serial_rollouts_per_s"] = len(A) / dt
            out["serial_ms_per_phase"] = _phases(rs)
            n_r = max(4, len(A) // 4)
            t0 = time.perf_counter()
            rr = serial.run(None, A[:n_r], view=view, size=args.render_size, render_truncated=True)
            out["serial_rendered_rollouts_per_s"] = n_r / (time.perf_counter() - t0)
            out["serial_rendered_ms_per_phase"] = _phases(rr)
            out["truncated_fraction"] = float(np.mean([r.truncated for r in rs]))

            world = schemas.load(world_json, World)
            task = get_task(world.task)
            names = role_name_map(world, schemas.load(twin_json, Twin))
            score = oracle_score_fn(task, world.goal, names)
            cfg = small_preset(samples=30, iterations=3, render_size=32)
            cmp = {}
            for name, critic in (("oracle", OracleCritic(score)), ("random", RandomCritic(seed=1))):
                res = cem(
                    serial,
                    None,
                    critic,
                    world.instruction,
                    world.instruction,
                    view,
                    cfg,
                    np.random.default_rng(1),
                    evaluate=score,
                )
                final = serial.run(None, [res.action])[0]
                cmp[name] = {
                    "sample_progress_per_iteration": [s["all"] for s in res.scores],
                    "final_mean_progress": score(final),
                }
            out["cem_30x3"] = cmp
        if args.workers > 0:
            t0 = time.perf_counter()
            with make_runner(twin_json, args.workers) as pool:
                out["pool_start_s"] = time.perf_counter() - t0
                pool.run(None, A[: 2 * args.workers])
                t0 = time.perf_counter()
                rp = pool.run(None, A)
                out["pool_rollouts_per_s"] = len(A) / (time.perf_counter() - t0)
            out["pool_workers"] = args.workers
            out["pool_speedup"] = out["pool_rollouts_per_s"] / out["serial_rollouts_per_s"]
            out["pool_equals_serial"] = results_equal(rs, rp)
        out["load_average"] = os.getloadavg()
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
