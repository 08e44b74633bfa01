"""Every manifest reader validates and names the file and the field that is wrong."""

import json
from pathlib import Path

import pytest

from pwtf import schemas

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"
KINDS = {"cameras.json": schemas.Cameras, "world.json": schemas.World, "twin.json": schemas.Twin,
         "episode.json": schemas.Episode}


@pytest.mark.parametrize("name", sorted(KINDS))
def test_fixture_loads_and_roundtrips(name, tmp_path):
    obj = schemas.load(FIXTURES / name, KINDS[name])
    schemas.save(tmp_path / name, obj)
    again = schemas.load(tmp_path / name, KINDS[name])
    assert again == obj


def _broken(tmp_path, name, mutate):
    data = json.loads((FIXTURES / name).read_text())
    mutate(data)
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return path


@pytest.mark.parametrize(
    "name, mutate, field",
    [
        ("cameras.json", lambda d: d["frames"][0].__setitem__("c2w", [[1, 0, 0]]), "frames[0]"),
        ("cameras.json", lambda d: d.__setitem__("width", "320"), "width"),
        ("world.json", lambda d: d["objects"][0]["pose"].__setitem__("quaternion", [0, 0, 0, 2]), "objects[0].pose"),
        ("world.json", lambda d: d["objects"][0]["joints"][0].__setitem__("type", "screw"), "objects[0].joints[0].type"),
        ("twin.json", lambda d: d["objects"][0].pop("urdf"), "objects[0].urdf"),
        ("twin.json", lambda d: d.__setitem__("colour", "red"), "unknown field"),
        ("episode.json", lambda d: d["steps"][0].__setitem__("action", "up"), "steps[0].action"),
    ],
)
def test_bad_field_is_named(tmp_path, name, mutate, field):
    path = _broken(tmp_path, name, mutate)
    with pytest.raises(schemas.SchemaError) as err:
        schemas.load(path, KINDS[name])
    assert field in str(err.value) and str(path) in str(err.value)


def test_unknown_version_is_refused(tmp_path):
    path = _broken(tmp_path, "twin.json", lambda d: d.__setitem__("version", 99))
    with pytest.raises(schemas.SchemaError, match="unknown pwtf.twin version 99"):
        schemas.load(path, schemas.Twin)


def test_wrong_kind_is_refused():
    with pytest.raises(schemas.SchemaError, match="expected 'pwtf.twin'"):
        schemas.load(FIXTURES / "world.json", schemas.Twin)


def test_missing_file_names_the_fix(tmp_path):
    with pytest.raises(schemas.StageError, match="dvc repro"):
        schemas.load(tmp_path / "nope.json", schemas.Twin)


def test_metric_keys_checked():
    with pytest.raises(schemas.SchemaError, match="registered_fraction"):
        schemas.check_metrics("poses", {"registered": 3, "total": 4})
