"""The planning step of ``bench/plan.py`` under two code trees, back to back in one run.

    git worktree add /tmp/old <commit>
    .venv/bin/python bench/plan_ab.py --old /tmp/old [--new .] [--twin data/twin/<scene>/twin.json]
                                      [--rounds 3] [--steps 2] [--json out.json]

On a loaded machine a timing from one run cannot be compared with one from another: this runs
the same planning step (90 candidates x 3 CEM iterations, every candidate rendered at 256 px by
the layered renderer, 2 worker processes, the random critic with seed 0, from ``bench/plan.py``'s
start state) alternately under each tree (ABAB..., ``--rounds`` times; each time a fresh pool in a
subprocess whose ``PYTHONPATH`` is that tree, ``--steps`` planning steps on it). Printed per tree:
the workers' CPU seconds per step (the figure to compare: the wall time waits for cores other jobs
hold), wall seconds, the per-rollout phase times summed in the workers (wall, so inflated by the
load), and a hash of each step's picks and final mean (equal hashes: the same decisions); then the
ratio new/old of the minimum and of the median CPU per step.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_MARK = "PLAN_AB_RESULT "


def _step(twin: Path, steps: int, workers: int, above: str) -> dict:
    """In a subprocess under one tree: a pool, a warm-up batch, then ``steps`` planning steps."""
    import numpy as np
    import torch

    torch.set_num_threads(1)
    sys.path.insert(0, str(Path(__file__).resolve().parent))  # this file's bench/plan.py:
    import plan as bench_plan  # the same start state for both trees

    from pwtf.plan.cem import CemConfig, cem, sample
    from pwtf.sim.layered import LayeredRenderer
    from pwtf.sim.pool import make_runner
    from pwtf.twin.load import load
    from pwtf.vlm import RandomCritic

    out: dict = {"cpu_s": [], "wall_s": [], "phases_ms": [], "decisions": []}
    with tempfile.TemporaryDirectory() as tmp:
        state, _ = bench_plan._start_state(twin, Path(tmp) / "start.bullet", above)
        cfg = CemConfig(samples=90, iterations=3, group=5, render_size=256)
        warm = sample(np.random.default_rng(0), np.zeros(7), np.asarray(cfg.init_std), 30, False)
        tw = load(twin)
        view = tw.view("front")
        tw.close()
        with make_runner(twin, workers, render_fn=LayeredRenderer()) as pool:
            pool.run(state, warm, view=view, size=256, render_truncated=True)  # JIT, caches
            for _ in range(steps):
                t0 = time.perf_counter()
                res = cem(pool, state, RandomCritic(seed=0), "i", "s", view, cfg, np.random.default_rng(0))
                out["wall_s"].append(round(time.perf_counter() - t0 - res.timings_s["critic"], 2))
                out["cpu_s"].append(round(res.timings_s["cpu"], 2))
                skip = ("simulate", "critic", "cpu")
                phases = {k: 1000 * v / res.rollouts for k, v in res.timings_s.items() if k not in skip}
                out["phases_ms"].append({k: round(v, 2) for k, v in sorted(phases.items())})
                key = json.dumps([it.picks for it in res.iterations] + [res.action])
                out["decisions"].append(hashlib.sha1(key.encode()).hexdigest()[:12])
                out["rollouts"], out["truncated"] = res.rollouts, res.truncated
    out["load_average"] = [round(x, 2) for x in os.getloadavg()]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--old", required=True, help="root of the old code tree (e.g. a git worktree)")
    ap.add_argument("--new", default=str(Path(__file__).resolve().parents[1]), help="root of the new tree")
    ap.add_argument("--twin", default="", help="twin.json (default: bench/plan.py's choice)")
    ap.add_argument("--scene", default="cucumber_basket_s0")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--steps", type=int, default=2, help="planning steps per pool")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--above", default="", help="bench/plan.py --above: the object under the gripper")
    ap.add_argument("--json", default="")
    ap.add_argument("--_step", default="", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args._step:
        print(_MARK + json.dumps(_step(Path(args._step), args.steps, args.workers, args.above)), flush=True)
        return
    twin = args.twin
    if not twin:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        import plan as bench_plan

        twin = str(bench_plan._twin_path(args, Path(tempfile.mkdtemp()))[0])
    trees = {"old": str(Path(args.old).resolve()), "new": str(Path(args.new).resolve())}
    runs: dict = {k: [] for k in trees}
    for rnd in range(args.rounds):
        for name, tree in trees.items():
            env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=tree)
            cmd = [sys.executable, __file__, "--old", tree, "--_step", twin, "--above", args.above]
            cmd += ["--steps", str(args.steps), "--workers", str(args.workers)]
            r = subprocess.run(cmd, env=env, capture_output=True, text=True)
            lines = [x for x in r.stdout.splitlines() if x.startswith(_MARK)]
            if r.returncode or not lines:
                sys.exit(f"plan_ab: the {name} tree's step failed:\n{r.stderr[-3000:]}")
            d = json.loads(lines[0][len(_MARK) :])
            runs[name].append(d)
            print(f"round {rnd} {name}: cpu {d['cpu_s']} s, wall {d['wall_s']} s, decisions {d['decisions']}, "
                  f"load {d['load_average']}", flush=True)  # fmt: skip
    summary: dict = {"twin": twin, "trees": trees}
    for name in trees:
        cpu = [c for d in runs[name] for c in d["cpu_s"]]
        summary[name] = {
            "cpu_s_per_step": cpu,
            "cpu_s_min": min(cpu),
            "cpu_s_median": statistics.median(cpu),
            "wall_s_per_step": [w for d in runs[name] for w in d["wall_s"]],
            "phases_ms_per_rollout_last": runs[name][-1]["phases_ms"][-1],
            "decisions": sorted({h for d in runs[name] for h in d["decisions"]}),
            "rollouts": runs[name][-1]["rollouts"],
            "truncated": runs[name][-1]["truncated"],
        }
    o, n = summary["old"], summary["new"]
    summary["cpu_ratio_new_over_old_min"] = round(n["cpu_s_min"] / o["cpu_s_min"], 3)
    summary["cpu_ratio_new_over_old_median"] = round(n["cpu_s_median"] / o["cpu_s_median"], 3)
    summary["same_decisions"] = o["decisions"] == n["decisions"]
    text = json.dumps(summary, indent=2)
    print(text)
    if args.json:
        Path(args.json).write_text(text + "\n")


if __name__ == "__main__":
    main()
