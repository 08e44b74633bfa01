"""Stage `twin_metrics`: the reconstructed twin's objects against a synthetic scene's ground truth
(F-score@5 mm, volumetric IoU, centroid and volume errors, settling) — metrics only; nothing
downstream reads them.

    python stages/twin_metrics.py <scene>      (normally via `dvc repro twin_metrics@<scene>`)
"""

import sys

from _stage import run

from pwtf.io import StageError
from pwtf.scenes import load_scene
from pwtf.twin.metrics import main


def body(cfg, paths):
    manifest, _ = load_scene(paths.scan, "twin_metrics")
    if not manifest.ground_truth:
        raise StageError(
            "twin_metrics",
            f"{manifest.name} is a capture: there is no ground truth to compare with",
            paths.scan / "scene.json",
            "run twin_metrics on synthetic scenes only",
        )
    m = main(
        paths.stage("twin") / "twin.json",
        paths.scan / manifest.ground_truth / "world.json",
        paths.stage("twin_metrics"),
    )
    parts = [
        f"{k} worst {v['worst_movable']:.3g} ({'met' if v['met'] else 'MISSED'} {v['target']})"
        for k, v in m["targets"].items()
    ]
    return "; ".join(parts) or "no movable objects"


if __name__ == "__main__":
    sys.exit(run("twin_metrics", body, __doc__))
