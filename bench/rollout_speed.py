"""Rollout cost of the speed options of issue 7 against the defaults, in one run, and what they change.

    .venv/bin/python bench/rollout_speed.py [--twin data/twin/<scene>/twin.json] [--n 60] [--reps 3]
                                            [--size 256] [--pool-reps 3] [--json out.json]

Both settings run in this process on their own copy of the twin from the same start state as
``bench/plan.py`` (the open gripper 4 cm above the twin's last movable object), with the same
candidates (CEM's first sample, seed 0), interleaved ``--reps`` times; the CPU time per rollout
(``time.process_time``: simulation + layered rendering at ``--size``) is the minimum over the
repetitions, so other processes' load inflates it less than wall time. Printed per setting: CPU ms
per rollout and per phase, and the fraction of rollouts whose objects moved enough to be
re-rendered.

Agreement with the default setting, per rollout: the largest distance between an object's final
position in the two runs (mm), how many rollouts differ in truncation or in the grasped object.
The same figures for two null changes in the default setting show how far chaotic contacts alone
spread the outcomes: 'null' moves every action by 1e-6 (1 um, 1 urad); 'reversed' runs the same
candidates in the opposite order (a rollout restored from the saved state still depends slightly
on the rollout before it in the same client, so the order matters).

default: ``ActionConfig()`` (pybullet's default solver threshold).
loose:  ``ActionConfig(solver_residual=1e-5)`` (opt-in: the solver stops iterating sooner).

The pool: the same candidates on a 2-worker pool sent in 2 chunks per worker (the default) and in
6, interleaved: wall time, and the pool's CPU share (the workers' CPU time
over wall x workers; 1.0 = both busy throughout; an unbalanced split leaves one idle at the end).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np


def _bench_plan():
    spec = importlib.util.spec_from_file_location("bench_plan", Path(__file__).with_name("plan.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _positions(results) -> np.ndarray:
    return np.array([[o.position for o in r.objects.values()] for r in results])


def agreement(results, ref) -> dict:
    """Per-rollout largest object-position difference (mm) against ``ref``, and flag changes."""
    dev = np.linalg.norm(_positions(results) - _positions(ref), axis=-1).max(1) * 1000
    return {
        "object_dev_mm_median": round(float(np.median(dev)), 4),
        "object_dev_mm_p90": round(float(np.percentile(dev, 90)), 3),
        "object_dev_mm_max": round(float(dev.max()), 2),
        "rollouts_over_1mm": round(float(np.mean(dev > 1.0)), 3),
        "truncation_differs": int(sum(a.truncated != b.truncated for a, b in zip(results, ref))),
        "grasp_differs": int(sum(a.grasped != b.grasped for a, b in zip(results, ref))),
    }


def _pool(twin_json, state, A, view, args) -> dict:
    from pwtf.sim.layered import LayeredRenderer
    from pwtf.sim.pool import PoolConfig, RolloutPool

    out: dict = {}
    pools = {k: RolloutPool(twin_json, PoolConfig(workers=2, chunks_per_worker=k), render_fn=LayeredRenderer())
             for k in (2, 6)}  # fmt: skip
    try:
        for pool in pools.values():
            pool.run(state, A[:4], view=view, size=args.size, render_truncated=True)
        walls: dict = {k: [] for k in pools}
        shares: dict = {k: [] for k in pools}
        for _ in range(args.pool_reps):
            for k, pool in pools.items():
                t0 = time.perf_counter()
                res = pool.run(state, A, view=view, size=args.size, render_truncated=True)
                wall = time.perf_counter() - t0
                walls[k].append(wall)
                shares[k].append(sum(r.timings_s["cpu"] for r in res) / (wall * pool.workers))
        for k in pools:
            out[f"chunks_per_worker_{k}"] = {
                "wall_s_min": round(min(walls[k]), 3),
                "wall_s_mean": round(float(np.mean(walls[k])), 3),
                "cpu_share_mean": round(float(np.mean(shares[k])), 3),
            }
    finally:
        for pool in pools.values():
            pool.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--twin", default="", help="twin.json (default: as bench/plan.py finds one)")
    ap.add_argument("--scene", default="cucumber_basket_s0")
    ap.add_argument("--n", type=int, default=60, help="candidates")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--pool-reps", type=int, default=3, help="0: skip the pool comparison")
    ap.add_argument("--json", default="")
    args = ap.parse_args()

    import torch

    torch.set_num_threads(1)
    from pwtf.plan.cem import CemConfig, sample
    from pwtf.sim.actions import ActionConfig
    from pwtf.sim.layered import LayeredRenderer
    from pwtf.sim.pool import Runner

    bp = _bench_plan()
    settings = {"default": ActionConfig(), "loose": ActionConfig(solver_residual=1e-5)}
    fig: dict = {}
    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        twin_json, kind = bp._twin_path(args, tmp)
        state, near = bp._start_state(twin_json, tmp / "start.bullet")
        fig.update(twin=str(twin_json), twin_kind=kind, gripper_above=near, candidates=args.n, size=args.size)
        A = sample(np.random.default_rng(0), np.zeros(7), np.asarray(CemConfig().init_std), args.n, False)
        runners = {k: Runner(twin_json, cfg, render_fn=LayeredRenderer()) for k, cfg in settings.items()}
        view = runners["default"].tw.view("front")
        for r in runners.values():  # warm-up: numba, the static layer, the start-state layers
            r.run(state, A[:2], view=view, size=args.size, render_truncated=True)
        names = (*settings, "null", "reversed")
        cpu = {k: [] for k in names}
        phases: dict = {}
        results: dict = {}
        for _ in range(args.reps):
            for name in names:
                r = runners.get(name, runners["default"])
                acts = {"null": A + 1e-6, "reversed": A[::-1]}.get(name, A)
                n0 = r.render_fn.rerendered
                c0 = time.process_time()
                out = r.run(state, acts, view=view, size=args.size, render_truncated=True)
                cpu[name].append(time.process_time() - c0)
                results[name] = out[::-1] if name == "reversed" else out
                phases[name] = {
                    k: round(1000 * float(np.mean([x.timings_s.get(k, 0.0) for x in out])), 2)
                    for k in ("ik", "step", "render", "render_objects", "render_gripper", "composite")
                }
                phases[name]["parts_rerendered_per_rollout"] = round(
                    (r.render_fn.rerendered - n0) / len(A), 3
                )
        for name in names:
            fig[name] = {
                "cpu_ms_per_rollout": round(1000 * min(cpu[name]) / len(A), 2),
                "wall_ms_per_phase_last_rep_load_dependent": phases[name],
                "agreement_with_default": agreement(results[name], results["default"]),
            }
        fig["cpu_ratio_loose_over_default"] = round(min(cpu["loose"]) / min(cpu["default"]), 3)
        for r in runners.values():
            r.close()
        if args.pool_reps:
            fig["pool"] = _pool(twin_json, state, A, view, args)
    fig["load_average_1_5_15"] = [round(x, 2) for x in os.getloadavg()]
    text = json.dumps(fig, indent=2)
    print(text)
    if args.json:
        Path(args.json).write_text(text + "\n")


if __name__ == "__main__":
    main()
