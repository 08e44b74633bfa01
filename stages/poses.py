"""Stage `poses`: keyframes, pycolmap SfM and the metric table frame from the chessboard.

    python stages/poses.py <scene>      (normally via `dvc repro poses@<scene>`)

Ground-truth cameras, where a synthetic scene has them, are read for metrics only.
"""

import sys

from _stage import run

from pwtf import board, schemas
from pwtf.config import as_dataclass
from pwtf.poses.export import PosesConfig, main
from pwtf.scenes import load_scene


def body(cfg, paths):
    manifest, media = load_scene(paths.scan, "poses")
    spec = board.BoardSpec(manifest.board.inner_cols, manifest.board.inner_rows, manifest.board.square_m)
    gt = None
    if manifest.ground_truth:
        gt = schemas.load(paths.scan / manifest.ground_truth / "cameras.json", schemas.Cameras, "poses")
    m = main(as_dataclass(PosesConfig, cfg.poses), media, spec, paths.stage("poses"), gt_cameras=gt)
    text = f"registered {m['registered']}/{m['total']}, reprojection {m['reprojection_error_px']:.2f} px"
    if "center_error_mm_median" in m:
        text += f", centre error {m['center_error_mm_median']:.1f} mm (median)"
    return text


if __name__ == "__main__":
    sys.exit(run("poses", body, __doc__))
