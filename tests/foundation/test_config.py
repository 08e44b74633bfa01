import pytest
from omegaconf.errors import ConfigAttributeError

from pwtf.config import STAGE_KEYS, compose, load_stage_config, stage_params, write_stage_configs
from pwtf.io import StageError


def test_profiles_set_their_values():
    ci, default = compose("cucumber_basket_s0", "ci"), compose("cucumber_basket_s0", "default")
    assert (ci.scan.width, ci.scan.height, ci.profile) == (320, 240, "ci")
    assert (default.scan.width, default.scan.frames) == (640, 90)
    assert compose("press_spacebar_s3", "gpu").scene.seed == 3


@pytest.mark.parametrize(
    "override, needle",
    [("scan.framez=3", "scan.framez"), ("scan.frames=many", "scan.frames"), ("+scan.extra=1", "extra"),
     ("scene.seed=-1", "scene.seed")],
)
def test_bad_overrides_name_the_key(override, needle):
    with pytest.raises(StageError) as err:
        compose("cucumber_basket_s0", "ci", [override])
    assert needle in str(err.value)


def test_unknown_scene_and_profile():
    with pytest.raises(StageError, match="unknown scene 'kitchen'"):
        compose("kitchen")
    with pytest.raises(StageError, match="unknown profile 'huge'"):
        compose("cucumber_basket_s0", "huge")


def test_stage_files_hold_only_declared_keys(tmp_path):
    pipeline = {"profile": "ci", "scenes": ["cucumber_basket_s0"], "overrides": []}
    write_stage_configs("cucumber_basket_s0", tmp_path, pipeline)
    assert sorted(p.stem for p in tmp_path.iterdir()) == sorted(STAGE_KEYS)
    cfg = load_stage_config(tmp_path / "scan.yaml", "scan")
    assert cfg.scan.frames == 36 and cfg.scene.seed == 0
    with pytest.raises(ConfigAttributeError):
        cfg.plan  # noqa: B018 - undeclared for scan: an error, not a silent default
    assert "seed" not in stage_params(compose("cucumber_basket_s0", "ci"), "poses")["scene"]


def test_missing_stage_config_names_the_fix(tmp_path):
    with pytest.raises(StageError, match="dvc repro config@"):
        load_stage_config(tmp_path / "scan.yaml", "scan")


def test_every_scene_composes_and_names_a_registered_task():
    from pwtf.config import available
    from pwtf.tasks import known_tasks

    scenes = available("scene")
    assert len([s for s in scenes if s.endswith(("_s0", "_s1", "_s2", "_s3", "_s4"))]) == 40
    for name in scenes:
        cfg = compose(name, "ci")
        assert cfg.scene.name == name
        if cfg.scene.kind == "synthetic":
            assert cfg.scene.task in known_tasks(), name
