"""A user's own capture is ingested like a synthetic scan; bad captures name the key and path."""

import pytest
from omegaconf import OmegaConf

from pwtf import schemas
from pwtf.config import SceneConfig
from pwtf.io import StageError
from pwtf.scenes import ingest_capture, load_scene


def _scene(**capture):
    cfg = OmegaConf.structured(SceneConfig)
    cfg.name, cfg.kind, cfg.instruction = "my_desk", "capture", "Put the green cucumber into the basket"
    for k, v in capture.items():
        cfg.capture[k] = v
    return cfg


def test_image_folder_capture_is_ingested(tmp_path, datasets_dir):
    cfg = _scene(images=str(datasets_dir / "kermit"))
    manifest = ingest_capture(cfg, tmp_path, tmp_path / "out")
    loaded, media = load_scene(tmp_path / "out", "poses")
    assert loaded == manifest and loaded.kind == "capture" and not loaded.ground_truth
    assert len(list(media.glob("*.jpg"))) == 11


def test_missing_video_names_key_and_path(tmp_path):
    cfg = _scene(video="data/captures/my_desk/scan.mp4")
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "keep.txt").write_text("previous good output")
    with pytest.raises(StageError) as err:
        ingest_capture(cfg, tmp_path, tmp_path / "out")
    text = str(err.value)
    assert "scene.capture.video" in text and "data/captures/my_desk/scan.mp4" in text
    assert (tmp_path / "out" / "keep.txt").read_text() == "previous good output"


def test_capture_needs_exactly_one_source(tmp_path):
    with pytest.raises(StageError, match="exactly one of"):
        ingest_capture(_scene(), tmp_path, tmp_path / "out")


def test_manifest_rejects_both_sources(tmp_path):
    m = schemas.SceneManifest(name="x", kind="capture", instruction="i",
                              board=schemas.BoardInfo(7, 6, 0.03), robot=schemas.RobotSpec(),
                              video="a.mp4")
    schemas.save(tmp_path / "scene.json", m)
    data = (tmp_path / "scene.json").read_text().replace('"images": ""', '"images": "imgs"')
    (tmp_path / "scene.json").write_text(data)
    with pytest.raises(schemas.SchemaError, match="exactly one"):
        schemas.load(tmp_path / "scene.json", schemas.SceneManifest)
