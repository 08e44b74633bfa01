"""Stage `scan`: render a synthetic scene's scan and ground truth, or ingest a user's capture.

    python stages/scan.py <scene>      (normally via `dvc repro scan@<scene>`)
"""

import sys

from _stage import run

from pwtf.config import project_root
from pwtf.scenes import ingest_capture, render_synthetic


def body(cfg, paths):
    if cfg.scene.kind == "capture":
        manifest = ingest_capture(cfg.scene, project_root(), paths.scan)
        return f"ingested capture {manifest.video or manifest.images} -> {paths.scan}"
    metrics = render_synthetic(cfg.scene, cfg.scan, paths.scan)
    return f"{metrics['frames']} frames {metrics['width']}x{metrics['height']} -> {paths.scan}"


if __name__ == "__main__":
    sys.exit(run("scan", body, __doc__))
