"""Per-candidate CPU of the layered renderer of an old code tree against this tree's, paired.

    git worktree add /tmp/old <commit>
    .venv/bin/python bench/render_ab.py --old /tmp/old [--twin data/twin/<scene>/twin.json]
                                        [--size 256] [--json out.json]

The planning step's candidates (``bench/plan_ab.py``'s step: 90 x 3 CEM, random critic, seed 0,
run serially here with this tree's renderer, its actions recorded) are replayed one by one: each
is simulated once, then rendered by both renderers in alternating order, each render's CPU time
(``time.thread_time``) taken on the same simulated state. The old renderer is the old tree's
``pwtf/sim/layered.py`` loaded as its own module beside this tree's (its imports resolve to this
tree's modules, whose functions it calls behave as before). Paired, on one core and in one
process, the comparison is far less exposed to the machine's load than two runs are. Printed: CPU
ms per candidate for simulation (the same code in both trees), each renderer, and the ratio of a
rendered rollout's CPU (simulation + render) new/old; the two renderers' agreement (PSNR, pixels
that differ) and whether the CEM step's decisions are those the old renderer gives.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _load_old_layered(old_root: Path):
    path = old_root / "pwtf" / "sim" / "layered.py"
    spec = importlib.util.spec_from_file_location("pwtf_old_layered", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


class _Recorder:
    """A runner that records every batch of candidate actions it is asked to simulate."""

    def __init__(self, runner):
        self.runner, self.batches = runner, []

    def run(self, state_file, actions, **kw):
        self.batches.append(np.asarray(actions, float).copy())
        return self.runner.run(state_file, actions, **kw)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--old", required=True, help="root of the old code tree")
    ap.add_argument("--twin", default="")
    ap.add_argument("--scene", default="cucumber_basket_s0")
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--above", default="", help="bench/plan.py --above: the object under the gripper")
    ap.add_argument("--limit", type=int, default=0, help="replay only the first N candidates")
    ap.add_argument("--json", default="")
    args = ap.parse_args()
    import torch

    torch.set_num_threads(1)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import plan as bench_plan

    from pwtf.plan.cem import CemConfig, cem
    from pwtf.sim.actions import execute
    from pwtf.sim.layered import LayeredRenderer, psnr
    from pwtf.sim.pool import make_runner
    from pwtf.vlm import RandomCritic

    old_mod = _load_old_layered(Path(args.old).resolve())
    fig: dict = {"old_layered": str(Path(args.old).resolve() / "pwtf/sim/layered.py")}
    with tempfile.TemporaryDirectory() as tmp:
        twin = Path(args.twin) if args.twin else bench_plan._twin_path(args, Path(tmp))[0]
        state, near = bench_plan._start_state(twin, Path(tmp) / "start.bullet", args.above)
        fig.update(twin=str(twin), gripper_above=near)
        cfg = CemConfig(samples=90, iterations=3, group=5, render_size=args.size)
        new_r, old_r = LayeredRenderer(), old_mod.LayeredRenderer()
        decisions = {}
        for name, ren in (("new", new_r), ("old", old_r)):
            with make_runner(twin, 0, render_fn=ren) as serial:
                rec = _Recorder(serial)
                view = serial.runner.tw.view("front")
                res = cem(rec, state, RandomCritic(seed=0), "i", "s", view, cfg, np.random.default_rng(0))
                decisions[name] = [it.picks for it in res.iterations] + [res.action]
                if name == "new":
                    actions = np.concatenate(rec.batches)
        if args.limit:
            actions = actions[: args.limit]
        fig["same_decisions"] = decisions["new"] == decisions["old"]
        with make_runner(twin, 0) as serial:
            tw, runner = serial.runner.tw, serial.runner
            sid = runner.use_state(state)
            view = tw.view("front")
            # Each renderer keeps its per-world state on the world (tw._layered_state): swap it.
            saved = {}

            def render(name):
                ren = new_r if name == "new" else old_r
                tw._layered_state = saved.get(name)
                c0 = time.thread_time()
                img = ren(tw, view, args.size)
                dt = time.thread_time() - c0
                saved[name] = tw._layered_state
                return img, dt

            for name, ren in (("new", new_r), ("old", old_r)):  # the start state's layers, warm
                tw._layered_state = None
                ren.begin_state(tw)
                saved[name] = tw._layered_state
                render(name)
            sim, cpu = [], {"new": [], "old": []}
            agree, differ = [], []
            for k, a in enumerate(actions):
                c0 = time.thread_time()
                execute(tw, sid, a, runner.action_cfg)
                sim.append(time.thread_time() - c0)
                imgs = {}
                for name in ("new", "old") if k % 2 == 0 else ("old", "new"):
                    imgs[name], dt = render(name)
                    cpu[name].append(dt)
                agree.append(psnr(imgs["new"], imgs["old"]))
                differ.append(int((imgs["new"] != imgs["old"]).any(-1).sum()))
    sim_ms = 1000 * float(np.mean(sim))
    ren_ms = {k: 1000 * float(np.mean(v)) for k, v in cpu.items()}
    fig.update(
        candidates=len(actions),
        cpu_ms_per_candidate={
            "simulate": round(sim_ms, 2),
            **{f"render_{k}": round(v, 2) for k, v in ren_ms.items()},
        },
        render_cpu_ratio_new_over_old=round(ren_ms["new"] / ren_ms["old"], 3),
        rendered_rollout_cpu_ratio_new_over_old=round((sim_ms + ren_ms["new"]) / (sim_ms + ren_ms["old"]), 3),
        psnr_new_vs_old_db={
            "min": round(float(np.min(agree)), 1),
            "median": round(float(np.median(agree)), 1),
        },
        images_identical=int(sum(d == 0 for d in differ)),
        pixels_differing_max=int(max(differ)),
        load_average_1_5_15=[round(x, 2) for x in os.getloadavg()],
    )
    text = json.dumps(fig, indent=2)
    print(text)
    if args.json:
        Path(args.json).write_text(text + "\n")


if __name__ == "__main__":
    main()
