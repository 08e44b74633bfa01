"""PLY read/write: exact round trip, 3DGS compatibility, clear errors."""

import numpy as np
import pytest
import torch

from pwtf.io import StageError
from pwtf.splat import random_gaussians
from pwtf.splat.ply import read_ply, write_ply


@pytest.mark.parametrize("sh_degree", [0, 1, 3])
def test_round_trip_is_exact(tmp_path, sh_degree):
    g = random_gaussians(257, sh_degree=sh_degree, seed=sh_degree)
    g.object_id = torch.randint(0, 5, (257,))
    path = write_ply(tmp_path / "out" / "gaussians.ply", g)
    h = read_ply(path)
    for name, v in g.state_dict().items():
        assert torch.equal(v, getattr(h, name)), name
    assert not list((tmp_path / "out").glob(".*"))  # no temporary left behind


def test_header_is_3dgs_layout(tmp_path):
    path = write_ply(tmp_path / "g.ply", random_gaussians(3, sh_degree=1))
    header = path.read_bytes().split(b"end_header")[0].decode()
    props = [line.split()[-1] for line in header.splitlines() if line.startswith("property")]
    assert props[:9] == ["x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"]
    assert props[9:18] == [f"f_rest_{i}" for i in range(9)]
    assert props[18:] == ["opacity", "scale_0", "scale_1", "rot_0", "rot_1", "rot_2", "rot_3", "object_id"]
    assert "format binary_little_endian 1.0" in header


def _write_custom(path, names, n=4, fmt="binary_little_endian"):
    dt = np.dtype([(nm, "<f4") for nm in names])
    data = np.zeros(n, dt)
    for nm in names:
        data[nm] = np.arange(n) + 1.0
    head = f"ply\nformat {fmt} 1.0\nelement vertex {n}\n"
    head += "".join(f"property float {nm}\n" for nm in names) + "end_header\n"
    path.write_bytes(head.encode() + data.tobytes())
    return path


BASE = [
    "x",
    "y",
    "z",
    "f_dc_0",
    "f_dc_1",
    "f_dc_2",
    "opacity",
    "scale_0",
    "scale_1",
    "rot_0",
    "rot_1",
    "rot_2",
    "rot_3",
]


def test_missing_property_names_file_and_property(tmp_path):
    path = _write_custom(tmp_path / "bad.ply", [n for n in BASE if n != "opacity"])
    with pytest.raises(StageError) as err:
        read_ply(path)
    assert "'opacity'" in str(err.value) and str(path) in str(err.value)


def test_3dgs_file_without_object_id_reads_as_static(tmp_path):
    path = _write_custom(tmp_path / "3dgs.ply", BASE + ["scale_2"] + [f"f_rest_{i}" for i in range(9)])
    g = read_ply(path)
    assert len(g) == 4 and g.sh_degree == 1 and int(g.object_id.abs().sum()) == 0


def test_other_errors(tmp_path):
    with pytest.raises(StageError, match="missing"):
        read_ply(tmp_path / "nope.ply")
    with pytest.raises(StageError, match="binary_little_endian"):
        read_ply(_write_custom(tmp_path / "a.ply", BASE, fmt="ascii"))
    good = write_ply(tmp_path / "t.ply", random_gaussians(10))
    (tmp_path / "trunc.ply").write_bytes(good.read_bytes()[:-7])
    with pytest.raises(StageError, match="truncated"):
        read_ply(tmp_path / "trunc.ply")
    (tmp_path / "junk.ply").write_bytes(b"hello\n")
    with pytest.raises(StageError, match="not a PLY"):
        read_ply(tmp_path / "junk.ply")
