"""Planner benchmark: one planning step of 90 candidates x 3 iterations, every scored candidate
rendered at 256x256 with the gripper by layered rendering, critic latency excluded.

    .venv/bin/python bench/plan.py [--twin data/twin/<scene>/twin.json] [--scene cucumber_basket_s0]
                                   [--workers 2] [--samples 90] [--iterations 3] [--size 256]

The twin: ``--twin`` if given, else the reconstructed twin ``data/twin/<scene>/twin.json``, else
the ground-truth twin ``data/twin_gt/<scene>/twin.json``, else a ground-truth twin of the scene's
task built in a temporary folder. Where the twin has no splats (the ground-truth twin), object and
background Gaussians are sampled from the true meshes, and the output says so.

The start state puts the open gripper a few centimetres above the twin's first movable object, so
candidates touch and move it. Printed: rollouts/s per process (no rendering, and with layered
rendering), time per phase (IK, stepping, rendering objects / gripper, compositing), layered vs
full rendering (time per image, PSNR of their agreement), the pool's speed-up over serial, and the
planning step's wall time against the 10 s target. Timings depend on the machine's load; the load
average is printed with them, and ratios are measured within one run.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np


def _twin_path(args, tmp: Path) -> tuple[Path, str]:
    if args.twin:
        return Path(args.twin), "given"
    root = Path(__file__).resolve().parents[1] / "data"
    for folder, what in (("twin", "reconstructed"), ("twin_gt", "ground truth")):
        path = root / folder / args.scene / "twin.json"
        if path.is_file():
            return path, what
    from pwtf.twin.fixtures import make_gt_twin

    task, _, seed = args.scene.rpartition("_s")
    _, twin = make_gt_twin(task, int(seed), tmp)
    return twin, "ground truth (built for the bench)"


def _start_state(twin_json: Path, out: Path, above: str = "") -> tuple[Path, str]:
    """Open gripper 4 cm above the twin's last movable object (or the object named ``above``),
    pointing down (simulated moves)."""
    from pwtf.sim.pool import save_state_file
    from pwtf.sim.robot import down_quat
    from pwtf.tasks.state import base_pose
    from pwtf.twin.load import load

    tw = load(twin_json)
    try:
        movable = [o.name for o in tw.twin.objects if o.movable]
        if above and above not in tw.bodies:
            raise SystemExit(f"--above {above!r}: the twin has no such object (it has {sorted(tw.bodies)})")
        target = above or (movable[-1] if movable else None)
        if target is not None:
            pos, _ = base_pose(tw.client, tw.bodies[target])
            tw.robot.move_to(pos + [0.0, 0.0, 0.10], down_quat(0.0))
            tw.robot.move_to(pos + [0.0, 0.0, 0.04], down_quat(0.0))
        return save_state_file(tw, out), target or "-"
    finally:
        tw.close()


def _mean_phases(results) -> dict[str, float]:
    keys = sorted({k for r in results for k in r.timings_s})
    return {k: round(1000 * float(np.mean([r.timings_s.get(k, 0.0) for r in results])), 2) for k in keys}


def _compare(args, twin_json, state, view, cfg) -> dict:
    """The planning step with the default ActionConfig and with ``--compare`` overrides, on two
    pools, interleaved ``--reps`` times: workers' CPU seconds per step (min), wall, ratio."""
    import dataclasses

    from pwtf.plan.cem import cem
    from pwtf.sim.actions import ActionConfig
    from pwtf.sim.layered import LayeredRenderer
    from pwtf.sim.pool import make_runner
    from pwtf.vlm import RandomCritic

    over = {}
    for kv in args.compare:
        key, _, value = kv.partition("=")
        # The value's own spelling decides its type ("30" -> int, "0.3" -> float): a field whose
        # default is None (solver_iterations) has no type to copy.
        over[key] = (
            None if value.lower() == "none" else int(value) if value.lstrip("-").isdigit() else float(value)
        )
    settings = {"default": ActionConfig(), "compare": dataclasses.replace(ActionConfig(), **over)}
    pools = {k: make_runner(twin_json, args.workers, a, LayeredRenderer()) for k, a in settings.items()}
    cpu: dict = {k: [] for k in pools}
    wall: dict = {k: [] for k in pools}
    try:
        for _ in range(max(1, args.reps)):
            for k, pool in pools.items():
                t0 = time.perf_counter()
                res = cem(pool, state, RandomCritic(seed=0), "i", "s", view, cfg, np.random.default_rng(0))
                wall[k].append(time.perf_counter() - t0 - res.timings_s["critic"])
                cpu[k].append(res.timings_s["cpu"])
    finally:
        for pool in pools.values():
            pool.close()
    out = {
        k: {
            "action": dataclasses.asdict(settings[k]),
            "cpu_s_in_workers_min": round(min(cpu[k]), 2),
            "estimate_s_on_idle_cores": round(min(cpu[k]) / args.workers, 2),
            "wall_s_excluding_critic_min": round(min(wall[k]), 2),
        }
        for k in pools
    }
    out["cpu_ratio_default_over_compare"] = round(min(cpu["default"]) / min(cpu["compare"]), 3)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--twin", default="", help="twin.json to plan in (default: see the module doc)")
    ap.add_argument("--scene", default="cucumber_basket_s0")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--samples", type=int, default=90)
    ap.add_argument("--iterations", type=int, default=3)
    ap.add_argument("--group", type=int, default=5)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--serial-rollouts", type=int, default=30, help="candidates timed serially")
    ap.add_argument("--target-s", type=float, default=10.0)
    ap.add_argument(
        "--above",
        default="",
        help="object the gripper starts 4 cm above (default: the twin's last movable object; in a "
        "reconstructed twin whose target is movable too that is the target, e.g. the basket)",
    )
    ap.add_argument("--json", default="", help="also write the figures to this JSON file")
    ap.add_argument(
        "--compare",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="ActionConfig overrides for a second pool in the same run (e.g. solver_iterations=50, "
        "pybullet's default): both run the planning step --reps times, interleaved; printed: "
        "the workers' CPU per step of each (min over reps) and their ratio",
    )
    ap.add_argument("--reps", type=int, default=1, help="planning steps per setting with --compare")
    args = ap.parse_args()

    import torch

    torch.set_num_threads(1)
    from pwtf.plan.cem import CemConfig, cem, sample
    from pwtf.sim.layered import LayeredRenderer, psnr
    from pwtf.sim.pool import make_runner
    from pwtf.vlm import RandomCritic

    fig: dict = {"cpus": os.cpu_count()}
    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        twin_json, twin_kind = _twin_path(args, tmp)
        state, near = _start_state(twin_json, tmp / "start.bullet", args.above)
        fig.update(twin=str(twin_json), twin_kind=twin_kind, gripper_above=near)
        cfg = CemConfig(
            samples=args.samples, iterations=args.iterations, group=args.group, render_size=args.size
        )
        A = sample(
            np.random.default_rng(0), np.zeros(7), np.asarray(cfg.init_std), args.serial_rollouts, False
        )
        renderer = LayeredRenderer()

        # --- serial, one process
        with make_runner(twin_json, 0, render_fn=renderer) as serial:
            tw = serial.runner.tw
            t0 = time.perf_counter()
            renderer._ensure(tw)
            fig["gaussians"] = renderer.splats.count()
            fig["gaussians_source"] = renderer.splats.source
            fig["gaussians_sampling_s"] = round(time.perf_counter() - t0, 2)
            view = tw.view("front")
            serial.run(state, A[:2], view=view, size=args.size, render_truncated=True)  # warm-up, JIT
            t0, c0 = time.perf_counter(), time.process_time()
            plain = serial.run(state, A)
            dt_plain, cpu_plain = time.perf_counter() - t0, time.process_time() - c0
            t0, c0 = time.perf_counter(), time.process_time()
            rendered = serial.run(state, A, view=view, size=args.size, render_truncated=True)
            dt_rendered, cpu_rendered = time.perf_counter() - t0, time.process_time() - c0
            fig["serial_rollouts_per_s"] = round(len(A) / dt_plain, 2)
            fig["serial_rendered_rollouts_per_s"] = round(len(A) / dt_rendered, 2)
            # CPU time is what a core of its own would take (the wall time above includes waiting
            # for the cores other processes hold).
            fig["cpu_ms_per_rollout"] = round(1000 * cpu_plain / len(A), 2)
            fig["cpu_ms_per_rendered_rollout"] = round(1000 * cpu_rendered / len(A), 2)
            fig["cpu_rendered_rollouts_per_s_per_process"] = round(len(A) / cpu_rendered, 2)
            fig["ms_per_rollout_phase"] = _mean_phases(rendered)
            fig["objects_moved_fraction"] = round(renderer.rerendered / max(1, len(A) + 2), 3)
            fig["truncated_fraction"] = round(float(np.mean([r.truncated for r in plain])), 3)
            # Layered vs full rendering of the same futures.
            from pwtf.sim.actions import execute

            t_lay, t_full, agree = [], [], []
            sid = serial.runner.use_state(state)
            for a in A[: min(10, len(A))]:
                execute(tw, sid, a)
                t0 = time.perf_counter()
                img_l = renderer(tw, view, args.size)
                t_lay.append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                img_f = renderer.full(tw, view, args.size)
                t_full.append(time.perf_counter() - t0)
                agree.append(psnr(img_l, img_f))
            fig["layered_ms_per_image"] = round(1000 * float(np.mean(t_lay)), 1)
            fig["full_ms_per_image"] = round(1000 * float(np.mean(t_full)), 1)
            fig["layered_speedup_over_full"] = round(float(np.mean(t_full) / np.mean(t_lay)), 1)
            fig["layered_vs_full_psnr_db"] = {
                "mean": round(float(np.mean(agree)), 2),
                "min": round(float(np.min(agree)), 2),
            }
            from PIL import Image

            if args.json:
                Image.fromarray(np.concatenate([img_l, img_f], 1)).save(Path(args.json).with_suffix(".png"))

        # --- pool, and the planning step
        if args.workers > 0:
            t0 = time.perf_counter()
            with make_runner(twin_json, args.workers, render_fn=LayeredRenderer()) as pool:
                fig["pool_start_s"] = round(time.perf_counter() - t0, 2)
                pool.run(state, A[: 2 * args.workers], view=view, size=args.size, render_truncated=True)
                t0 = time.perf_counter()
                pooled = pool.run(state, A, view=view, size=args.size, render_truncated=True)
                dt_pool = time.perf_counter() - t0
                cpu_pool = sum(r.timings_s["cpu"] for r in pooled)
                # How much of its cores the pool got: 1.0 = both workers busy all the time.
                fig["pool_cpu_share"] = round(cpu_pool / (dt_pool * args.workers), 2)
                fig["pool_speedup_cpu_time"] = round(cpu_rendered / (cpu_pool / args.workers), 2)
                fig["pool_workers"] = args.workers
                fig["pool_rendered_rollouts_per_s"] = round(len(A) / dt_pool, 2)
                fig["pool_speedup_over_serial"] = round(dt_rendered / dt_pool, 2)
                t0 = time.perf_counter()
                res = cem(pool, state, RandomCritic(seed=0), "i", "s", view, cfg, np.random.default_rng(0))
                wall = time.perf_counter() - t0
        else:
            with make_runner(twin_json, 0, render_fn=LayeredRenderer()) as runner:
                t0 = time.perf_counter()
                res = cem(runner, state, RandomCritic(seed=0), "i", "s", view, cfg, np.random.default_rng(0))
                wall = time.perf_counter() - t0
        if args.compare and args.workers > 0:
            fig["compare"] = _compare(args, twin_json, state, view, cfg)
        plan_s = wall - res.timings_s["critic"]
        n = res.rollouts
        idle_est = res.timings_s["cpu"] / max(1, args.workers)  # CPU seconds the workers used
        fig["planning_step"] = {
            "candidates_x_iterations": f"{args.samples} x {args.iterations} at {args.size} px",
            "workers": args.workers,
            "wall_s_excluding_critic": round(plan_s, 2),
            "target_s": args.target_s,
            "meets_target": bool(plan_s <= args.target_s),
            "cpu_s_in_workers": round(res.timings_s["cpu"], 2),
            "estimate_s_on_idle_cores": round(idle_est, 2),
            "estimate_meets_target": bool(idle_est <= args.target_s),
            "rollouts": n,
            "per_rollout_ms_summed_in_workers": {
                k: round(1000 * v / n, 2)
                for k, v in sorted(res.timings_s.items())
                if k not in ("simulate", "critic", "cpu")
            },
        }
        fig["load_average_1_5_15"] = [round(x, 2) for x in os.getloadavg()]
    text = json.dumps(fig, indent=2)
    print(text)
    if args.json:
        Path(args.json).write_text(text + "\n")


if __name__ == "__main__":
    main()
