"""Every task's scan registers in SfM and aligns to the table frame (ci size; slow: ~1 min a task)."""

import pytest

from pwtf import board, schemas
from pwtf.config import as_dataclass, compose
from pwtf.poses.export import PosesConfig
from pwtf.poses.export import main as poses_main
from pwtf.scenes import load_scene, render_synthetic
from pwtf.tasks import known_tasks


@pytest.mark.slow
@pytest.mark.parametrize("task", known_tasks())
def test_scan_registers(task, tmp_path):
    cfg = compose(f"{task}_s0", "ci")
    render_synthetic(cfg.scene, cfg.scan, tmp_path / "scene")
    manifest, media = load_scene(tmp_path / "scene", "poses")
    spec = board.BoardSpec(manifest.board.inner_cols, manifest.board.inner_rows, manifest.board.square_m)
    gt = schemas.load(tmp_path / "scene" / "gt" / "cameras.json", schemas.Cameras)
    m = poses_main(as_dataclass(PosesConfig, cfg.poses), media, spec, tmp_path / "poses", gt_cameras=gt)
    assert m["registered_fraction"] >= 0.9, m["registered"]
    assert m["center_error_mm_median"] < 10.0
