"""Splat renderer timings per backend: forward and forward+backward, in one run.

    OMP_NUM_THREADS=1 python bench/splat_bench.py [--repeat 5] [--threads 1]

Scenes: surfels on a tabletop (plane + three boxes, oriented along the surfaces, like a fitted
scan) at 160x120 with 5k surfels and 320x240 with 20k. Times are medians over ``--repeat`` runs
after one warm-up (numba compiles or loads its cache there). Also times the pair sort, numpy vs
torch, on the same keys the torch renderer sorts (REFERENCE.md claims numpy is ~13x faster).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import numpy as np
import torch

from pwtf import geometry
from pwtf.splat import render
from pwtf.splat.model import from_points


def tabletop_surfels(n: int, seed: int = 0):
    """n surfels: 60% on a 0.6 m table, 40% on three boxes' faces; sized to tile the surfaces."""
    rng = np.random.default_rng(seed)
    n_table = int(0.6 * n)
    pts = [np.c_[rng.uniform(-0.3, 0.3, (n_table, 2)), np.zeros(n_table)]]
    nrm = [np.tile([0.0, 0.0, 1.0], (n_table, 1))]
    boxes = [((0.05, 0.03, 0.05), (0.05, 0.04, 0.05)), ((-0.1, -0.06, 0.04), (0.03, 0.05, 0.04)),
             ((0.1, -0.1, 0.03), (0.04, 0.04, 0.03))]  # fmt: skip
    per_box = (n - n_table) // len(boxes)
    for i, (centre, half) in enumerate(boxes):
        half = np.array(half)
        k = per_box if i < len(boxes) - 1 else n - n_table - per_box * (len(boxes) - 1)
        axis = rng.integers(0, 3, k)
        sign = rng.choice([-1.0, 1.0], k)
        p = rng.uniform(-1, 1, (k, 3)) * half
        p[np.arange(k), axis] = sign * half[axis]
        nn = np.zeros((k, 3))
        nn[np.arange(k), axis] = sign
        pts.append(p + centre)
        nrm.append(nn)
    pts, nrm = np.concatenate(pts), np.concatenate(nrm)
    cols = 0.5 + 0.4 * np.sin(pts * 60 + rng.uniform(0, 6, 3))
    g = from_points(pts, cols, normals=nrm, opacity=0.8, seed=seed)
    return g


def timed(fn, repeat: int) -> tuple[float, float]:
    """Median wall-clock and process-CPU seconds (CPU time is steadier on a shared machine)."""
    fn()
    wall, cpu = [], []
    for _ in range(repeat):
        t, c = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return statistics.median(wall), statistics.median(cpu)


def bench_one(W: int, H: int, n: int, repeat: int, cuda: bool) -> dict:
    g = tabletop_surfels(n)
    K = geometry.intrinsics(0.9 * W, 0.9 * W, (W - 1) / 2, (H - 1) / 2)
    c2w = geometry.look_at([0.42, -0.34, 0.38], [0.0, 0.0, 0.03])
    pairs = int(render(g, K, c2w, W, H, backend="numba").n_contrib.sum())

    def fwd(backend, gs=g):
        with torch.no_grad():
            render(gs, K, c2w, W, H, backend=backend)

    def fwd_bwd(backend, gs=g):
        gg = gs.clone().requires_grad_()
        out = render(gg, K, c2w, W, H, backend=backend)
        (out.rgb.mean() + out.depth.mean() + out.normals.mean() + out.distortion.mean()).backward()

    res = {"size": f"{W}x{H}", "n": n, "pairs/px": pairs / (W * H)}
    res["torch fwd"] = timed(lambda: fwd("torch"), repeat)
    res["torch fwd+bwd"] = timed(lambda: fwd_bwd("torch"), repeat)
    res["numba fwd"] = timed(lambda: fwd("numba"), repeat)
    res["numba fwd+bwd"] = timed(lambda: fwd_bwd("numba"), repeat)  # the fit's CPU path
    if cuda:
        try:
            gc = g.to("cuda")

            def sync(f):
                f()
                torch.cuda.synchronize()

            res["gsplat fwd"] = timed(lambda: sync(lambda: fwd("gsplat", gc)), repeat)
            res["gsplat fwd+bwd"] = timed(lambda: sync(lambda: fwd_bwd("gsplat", gc)), repeat)
        except RuntimeError as exc:
            print(f"gsplat skipped: {exc}")
    # the pair sort the torch renderer's numpy path does, on keys of the same size
    keys = np.random.default_rng(0).integers(0, W * H * n, max(pairs, 1)).astype(np.int64)
    tk = torch.from_numpy(keys)
    res["sort numpy"] = timed(lambda: np.argsort(keys), repeat)
    res["sort torch"] = timed(lambda: torch.argsort(tk), repeat)
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--threads", type=int, default=1, help="torch.set_num_threads")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    cuda = torch.cuda.is_available()
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}, CUDA {'yes' if cuda else 'no'}")
    rows = [bench_one(W, H, n, args.repeat, cuda) for W, H, n in ((160, 120, 5000), (320, 240, 20000))]
    print(f"load average {' '.join(f'{x:.1f}' for x in os.getloadavg())} on {os.cpu_count()} CPUs")
    for r in rows:
        print(f"\n{r['size']}, {r['n']} surfels, {r['pairs/px']:.1f} composited surfels per pixel")
        print(f"  {'':16s} {'wall ms':>9s} {'cpu ms':>9s}")
        for k, v in r.items():
            if k in ("size", "n", "pairs/px"):
                continue
            print(f"  {k:16s} {v[0] * 1e3:9.1f} {v[1] * 1e3:9.1f}")
        for i, what in enumerate(("wall", "cpu")):
            print(
                f"  {what}: numba fwd {r['torch fwd'][i] / r['numba fwd'][i]:.1f}x faster than torch fwd; "
                f"numba fwd+bwd {r['torch fwd+bwd'][i] / r['numba fwd+bwd'][i]:.1f}x faster than torch fwd+bwd; "
                f"torch fwd+bwd / fwd = {r['torch fwd+bwd'][i] / r['torch fwd'][i]:.1f}; "
                f"numpy argsort {r['sort torch'][i] / r['sort numpy'][i]:.1f}x faster than torch.argsort"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
