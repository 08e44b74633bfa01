import pytest

from pwtf.io import StageError, atomic_path, write_json


def test_failed_write_keeps_previous_output(tmp_path):
    out = tmp_path / "stage_out"
    with atomic_path(out) as tmp:
        tmp.mkdir()
        (tmp / "a.txt").write_text("good")
    with pytest.raises(RuntimeError):
        with atomic_path(out) as tmp:
            tmp.mkdir()
            (tmp / "a.txt").write_text("half")
            raise RuntimeError("interrupted")
    assert (out / "a.txt").read_text() == "good"
    assert [p.name for p in tmp_path.iterdir()] == ["stage_out"], "temporary files left behind"


def test_unwritable_folder_is_named(tmp_path):
    blocker = tmp_path / "not_a_folder"
    blocker.write_text("")
    with pytest.raises(StageError, match="cannot create output folder") as err:
        write_json(blocker / "out" / "x.json", {})
    assert "not_a_folder" in str(err.value)


def test_nan_is_refused(tmp_path):
    with pytest.raises(ValueError):
        write_json(tmp_path / "m.json", {"psnr": float("nan")})
    assert not (tmp_path / "m.json").exists()
