"""Stage `splat`: 2D Gaussian splats fitted to the posed keyframes (CPU; CUDA when present).

    python stages/splat.py <scene>      (normally via `dvc repro splat@<scene>`)

Ground-truth depth, where a synthetic scene has it, is read for metrics only.
"""

import sys

from _stage import run

from pwtf.config import as_dataclass
from pwtf.scenes import load_scene
from pwtf.splat.stage import SplatStageConfig, main


def body(cfg, paths):
    manifest, _ = load_scene(paths.scan, "splat")
    gt = paths.scan / manifest.ground_truth if manifest.ground_truth else None
    m = main(paths.stage("poses"), paths.stage("splat"), as_dataclass(SplatStageConfig, cfg.splat), gt)
    depth = f", depth error {m['depth_error_mm_median']:.1f} mm" if "depth_error_mm_median" in m else ""
    return (
        f"{m['num_gaussians']} surfels in {m['fit_time_s']:.0f} s ({m['fit_cpu_s']:.0f} s CPU), "
        f"held-out PSNR {m['psnr']:.2f} dB"
        f"{depth}"
    )


if __name__ == "__main__":
    sys.exit(run("splat", body, __doc__))
