"""One splat fit on a scene's cached poses, as the stage runs it, with CPU-time accounting.

    OMP_NUM_THREADS=1 python bench/splat_fit_levers.py --poses data/poses/<scene> \
        --gt data/scenes/<scene>/gt [--profile default] [--set splat.train.iterations=300 ...] \
        [--cprofile 50] [--planning] [--json out.json]

The machine is shared, so wall time says little: the fit's process CPU time (``time.process_time``,
all threads of this process) bounds its idle wall time at the configured torch thread count. Prints
one JSON object: held-out PSNR (exposure-matched, as the stage reports it), raw PSNR, SSIM, the
median depth error on the ground-truth frames, surfel count, CPU and wall seconds of the fit and
per step. ``--cprofile N`` instead profiles N steps and prints the top functions by own time.
"""

from __future__ import annotations

import argparse
import cProfile
import dataclasses
import io
import json
import pstats
import resource
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pwtf.config import as_dataclass, compose  # noqa: E402
from pwtf.splat import stage as st  # noqa: E402
from pwtf.splat.train import evaluate, fit_scene  # noqa: E402


def load_inputs(poses_dir: Path, cfg: st.SplatStageConfig):
    """Training views, held-out views, SfM points and background exactly as the stage builds them."""
    cams = st.schemas.load(poses_dir / "cameras.json", st.schemas.Cameras, "splat")
    train_idx, held_idx = st.split_holdout(len(cams.frames), cfg.holdout_fraction, cfg.holdout_gap)
    imgs, K, c2ws = st._load_images(cams, poses_dir, train_idx, cfg.train_width)
    held = st._load_images(cams, poses_dir, held_idx, cfg.eval_width)
    xyz, rgb = st._points(poses_dir, cfg.max_init_points, cfg.train.seed)
    bg = st.background_colour(imgs, cfg.background)
    return (imgs, K, c2ws), held, (xyz, rgb), bg


def step_cost(ply: Path, imgs, K, c2ws, cfg, n: int = 8) -> dict:
    """CPU ms per training step (L1 + SSIM + the 2DGS regularisers, backward, Adam) starting from a
    fitted model, torch vs numba alternating in this process: the cost at the end of a fit."""
    import torch

    from pwtf.splat.ply import read_ply
    from pwtf.splat.render import render
    from pwtf.splat.train import _prep_views, depth_normals, ssim

    torch.set_num_threads(max(1, int(cfg.num_threads)))
    im, Ks, cams = _prep_views(imgs, K, c2ws, "cpu")
    H, W = im.shape[1:3]
    g0 = read_ply(ply)
    views = list(range(0, len(im), 3))

    def run(backend: str, k: int) -> float:
        g = g0.clone().requires_grad_()
        opt = torch.optim.Adam(list(g.params().values()), lr=1e-4)
        c0 = time.process_time()
        for v in views[:k]:
            out = render(g, Ks[v], cams[v], W, H, backend=backend)
            pred = out.rgb.clamp(0, 1)
            loss = (1 - cfg.ssim_lambda) * (pred - im[v]).abs().mean() + cfg.ssim_lambda * (
                1 - ssim(pred, im[v])
            )
            n_surf = depth_normals(out.depth, Ks[v], cams[v]) * out.alpha.detach()[..., None]
            loss = loss + cfg.normal_lambda * (1 - (out.normals * n_surf).sum(-1))[1:-1, 1:-1].mean()
            loss = loss + cfg.dist_lambda * out.distortion.mean()
            loss.backward()
            opt.step()
            opt.zero_grad()
        return (time.process_time() - c0) / k * 1000

    run("numba", 2), run("torch", 2)  # warm-up (numba loads its cache)
    res = {"surfels": len(g0), "size": [W, H], "torch_ms": [], "numba_ms": []}
    for b in ("numba", "torch", "numba", "torch"):
        res[f"{b}_ms"].append(round(run(b, n), 1))
    return res


def mesh_metrics(g, poses_dir: Path, gt_dir: Path, mesh_cfg, out_dir: Path) -> dict:
    """The mesh stage on this fit (TSDF of its median depth from the scan's cameras): chamfer,
    accuracy and completeness in mm against the true surface of ``gt_dir/world.json``."""
    from pwtf.mesh.ground_truth import world_surface
    from pwtf.mesh.stage import main as mesh_main
    from pwtf.mesh.stage import rendered_depth_source
    from pwtf.mesh.tsdf import MeshConfig
    from pwtf.splat.render import render

    cams_json = poses_dir / "cameras.json"
    cams = st.schemas.load(cams_json, st.schemas.Cameras, "mesh")
    depth = rendered_depth_source(render, g, cams, backend="numba")
    gt = world_surface(gt_dir / "world.json")
    m = mesh_main(cams_json, depth, out_dir, as_dataclass(MeshConfig, mesh_cfg), gt_mesh=gt)
    return {k: round(float(m[k]), 3) for k in ("chamfer_mm", "accuracy_mm", "completeness_mm") if k in m}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=Path, required=True, help="data/poses/<scene>")
    ap.add_argument(
        "--gt", type=Path, default=None, help="data/scenes/<scene>/gt (depth error, planning views)"
    )
    ap.add_argument("--scene", default="cucumber_basket_s0")
    ap.add_argument("--profile", default="default")
    ap.add_argument(
        "--set", action="append", default=[], help="Hydra override, e.g. splat.train.iterations=300"
    )
    ap.add_argument(
        "--cprofile", type=int, default=0, help="profile this many steps and print the top functions"
    )
    ap.add_argument("--planning", action="store_true", help="also score the four planning views")
    ap.add_argument("--step-cost", type=Path, default=None, metavar="PLY",
                    help="instead of a fit: CPU ms/step of both backends starting from this fitted model")  # fmt: skip
    ap.add_argument("--json", type=Path, default=None, help="also write the result here")
    ap.add_argument("--mesh", type=Path, default=None, metavar="DIR",
                    help="also run the mesh stage on the fit into DIR and report chamfer (needs --gt)")  # fmt: skip
    ap.add_argument("--mesh-from", type=Path, default=None, metavar="SPLAT_DIR",
                    help="instead of a fit: mesh SPLAT_DIR/gaussians.ply into --mesh DIR")  # fmt: skip
    ap.add_argument("--label", default="")
    ap.add_argument("--out", type=Path, default=None,
                    help="also write the fit here: gaussians.ply, appearance.json (for bench/splat_error_map.py)")  # fmt: skip
    a = ap.parse_args(argv)

    conf = compose(a.scene, a.profile, a.set)
    cfg = as_dataclass(st.SplatStageConfig, conf.splat)
    if a.mesh_from is not None:
        from pwtf.splat.ply import read_ply

        res = mesh_metrics(read_ply(a.mesh_from / "gaussians.ply"), a.poses, a.gt, conf.mesh, a.mesh)
        print(json.dumps(res))
        return res
    (imgs, K, c2ws), (h_imgs, h_K, h_c2w), (xyz, rgb), bg = load_inputs(a.poses, cfg)
    tcfg = dataclasses.replace(cfg.train, checkpoint_dir=None, background=bg, progress=False)
    if a.step_cost is not None:
        res = step_cost(a.step_cost, imgs, K, c2ws, tcfg)
        print(json.dumps(res))
        return res
    if a.cprofile:
        tcfg = dataclasses.replace(tcfg, iterations=a.cprofile)
        prof = cProfile.Profile(time.process_time)
        c0 = time.process_time()
        prof.enable()
        fit_scene(imgs, K, c2ws, xyz, rgb, tcfg)
        prof.disable()
        cpu = time.process_time() - c0
        s = io.StringIO()
        pstats.Stats(prof, stream=s).sort_stats("tottime").print_stats(30)
        print(s.getvalue())
        print(f"{a.cprofile} steps: {cpu:.1f} s CPU, {cpu / a.cprofile * 1000:.0f} ms/step")
        return {}
    hist: list = []
    c0, w0 = time.process_time(), time.perf_counter()
    g, app = fit_scene(imgs, K, c2ws, xyz, rgb, tcfg, history=hist)
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    ev = evaluate(g, h_imgs, h_K, h_c2w, backend="numba", appearance=app, match_exposure=bool(tcfg.exposure))
    res = {
        "label": a.label,
        "overrides": a.set,
        "iterations": tcfg.iterations,
        "train_size": [int(imgs.shape[2]), int(imgs.shape[1])],
        "psnr": round(ev["psnr"], 3),
        "psnr_raw": round(ev["psnr_raw"], 3),
        "ssim": round(ev["ssim"], 4),
        "num_gaussians": len(g),
        "fit_cpu_s": round(cpu, 1),
        "fit_wall_s": round(wall, 1),
        "cpu_ms_per_step": round(cpu / tcfg.iterations * 1000, 1),
        "peak_memory_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        "threads": tcfg.num_threads,
    }
    if a.gt is not None:
        d = st._depth_error_mm(g, st._gt_depth_frames(a.gt))
        if d is not None:
            res["depth_error_mm_median"] = round(d, 3)
        if a.planning:
            views = st.planning_view_truth(a.gt)
            if views:
                pm = st._planning_metrics(g, app, views)
                res["psnr_planning_views"] = round(pm["psnr_planning_views"], 3)
    if a.mesh is not None and a.gt is not None:
        res.update(mesh_metrics(g, a.poses, a.gt, conf.mesh, a.mesh))
    if a.out is not None:
        from pwtf.io import write_json
        from pwtf.splat.ply import write_ply

        a.out.mkdir(parents=True, exist_ok=True)
        write_ply(a.out / "gaussians.ply", g)
        write_json(a.out / "appearance.json", app.to_json())
    print(json.dumps(res))
    if a.json:
        a.json.write_text(json.dumps(res, indent=1))
    return res


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    main()
