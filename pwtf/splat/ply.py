"""Read and write surfels in the usual 3DGS PLY layout (binary little-endian), plus ``object_id``.

Vertex properties, all float32 except ``object_id`` (int32):
``x y z nx ny nz f_dc_0..2 f_rest_0..(3K-1) opacity scale_0 scale_1 rot_0..3 object_id``.
As in 3DGS, ``opacity`` is the logit, ``scale_*`` are log standard deviations, ``rot_*`` is a wxyz
quaternion and ``f_rest`` is channel-major (all K red coefficients, then green, then blue).
``nx ny nz`` hold the disc normals (3DGS writes zeros there; readers ignore them). Files written by
3DGS/2DGS tools load too: a missing ``object_id`` reads as 0 (static) and a ``scale_2`` is ignored.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch

from pwtf.io import StageError, atomic_path

from .model import Gaussians

STAGE = "splat"
_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}  # fmt: skip
_REQUIRED = ["x", "y", "z", "f_dc_0", "f_dc_1", "f_dc_2", "opacity", "scale_0", "scale_1"] + [
    f"rot_{i}" for i in range(4)
]


def _fields(k_rest: int) -> list[tuple[str, str]]:
    names = ["x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"]
    names += [f"f_rest_{i}" for i in range(3 * k_rest)]
    names += ["opacity", "scale_0", "scale_1", "rot_0", "rot_1", "rot_2", "rot_3"]
    return [(n, "<f4") for n in names] + [("object_id", "<i4")]


def write_ply(path: str | os.PathLike, gaussians: Gaussians) -> Path:
    """Write ``gaussians`` to ``path`` atomically (a temporary sibling renamed into place)."""
    g = gaussians.detach().to("cpu")
    n, k = len(g), g.sh_rest.shape[1]
    data = np.empty(n, dtype=np.dtype(_fields(k)))
    cols = {
        "xyz": g.means.numpy(),
        "n": g.normals.numpy(),
        "dc": g.sh_dc.numpy(),
        # (N,K,3) -> channel-major (N,3K)
        "rest": g.sh_rest.transpose(1, 2).reshape(n, 3 * k).numpy(),
    }
    for i, c in enumerate("xyz"):
        data[c] = cols["xyz"][:, i]
        data["n" + c] = cols["n"][:, i]
    for i in range(3):
        data[f"f_dc_{i}"] = cols["dc"][:, i]
    for i in range(3 * k):
        data[f"f_rest_{i}"] = cols["rest"][:, i]
    data["opacity"] = g.opacity_logits.numpy()
    for i in range(2):
        data[f"scale_{i}"] = g.log_scales[:, i].numpy()
    for i in range(4):
        data[f"rot_{i}"] = g.quats[:, i].numpy()
    oid = g.object_id.numpy()
    if n and (oid.min() < np.iinfo(np.int32).min or oid.max() > np.iinfo(np.int32).max):
        raise StageError(STAGE, "object_id does not fit the PLY's int32 property", path)
    data["object_id"] = oid
    header = ["ply", "format binary_little_endian 1.0", "comment pwtf 2DGS surfels", f"element vertex {n}"]
    header += [f"property {'int' if name == 'object_id' else 'float'} {name}" for name, _ in _fields(k)]
    header += ["end_header"]
    with atomic_path(path, STAGE) as tmp:
        with open(tmp, "wb") as f:
            f.write(("\n".join(header) + "\n").encode("ascii"))
            f.write(data.tobytes())
    return Path(path)


def _parse_header(f, path) -> tuple[int, list[tuple[str, str]], int]:
    first = f.readline()
    if first.strip() != b"ply":
        raise StageError(STAGE, "not a PLY file (no 'ply' magic line)", path)
    n_vertex, props, fmt, current = None, [], None, None
    while True:
        line = f.readline()
        if not line:
            raise StageError(STAGE, "PLY header has no 'end_header' line", path)
        words = line.decode("ascii", errors="replace").split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "end_header":
            break
        if words[0] == "format":
            fmt = words[1]
        elif words[0] == "element":
            current = words[1]
            if current == "vertex":
                if props:
                    raise StageError(STAGE, "the 'vertex' element must come first in the PLY", path)
                n_vertex = int(words[2])
            elif n_vertex is None:
                raise StageError(STAGE, f"PLY element '{current}' precedes 'vertex'", path)
        elif words[0] == "property" and current == "vertex":
            if words[1] == "list":
                raise StageError(
                    STAGE, f"list property '{words[-1]}' is not supported in the vertex element", path
                )
            if words[1] not in _TYPES:
                raise StageError(STAGE, f"unknown PLY property type '{words[1]}' for '{words[2]}'", path)
            props.append((words[2], "<" + _TYPES[words[1]]))
    if fmt != "binary_little_endian":
        raise StageError(
            STAGE,
            f"PLY format is '{fmt}', only binary_little_endian is supported",
            path,
            "re-export the splats as binary little-endian PLY",
        )
    if n_vertex is None:
        raise StageError(STAGE, "PLY has no 'vertex' element", path)
    return n_vertex, props, f.tell()


def read_ply(path: str | os.PathLike, dtype: torch.dtype = torch.float32) -> Gaussians:
    """Read surfels from a 3DGS-layout PLY; raises :class:`StageError` naming the file and problem."""
    path = Path(path)
    if not path.is_file():
        raise StageError(
            STAGE, "Gaussian PLY file is missing", path, "run the splat stage first (dvc repro splat@<scene>)"
        )
    with open(path, "rb") as f:
        n, props, _ = _parse_header(f, path)
        names = [p for p, _ in props]
        missing = [r for r in _REQUIRED if r not in names]
        if missing:
            raise StageError(
                STAGE,
                f"PLY vertex element is missing propert{'y' if len(missing) == 1 else 'ies'} "
                + ", ".join(repr(m) for m in missing),
                path,
                "write the file with pwtf.splat.ply.write_ply or a 3DGS/2DGS exporter",
            )
        dt = np.dtype(props)
        raw = f.read(n * dt.itemsize)
        if len(raw) != n * dt.itemsize:
            raise StageError(
                STAGE,
                f"PLY is truncated: expected {n} vertices ({n * dt.itemsize} bytes), got {len(raw)} bytes",
                path,
            )
    data = np.frombuffer(raw, dtype=dt)
    rest = sorted((p for p in names if p.startswith("f_rest_")), key=lambda s: int(s[7:]))
    if len(rest) not in (0, 9, 24, 45) or rest != [f"f_rest_{i}" for i in range(len(rest))]:
        raise StageError(
            STAGE, f"PLY has {len(rest)} f_rest_* properties; expected 0, 9, 24 or 45 consecutive", path
        )
    k = len(rest) // 3

    def col(*cols):
        return np.stack([data[c].astype(np.float64) for c in cols], 1) if cols else np.zeros((n, 0))

    arrays = {
        "means": col("x", "y", "z"),
        "quats": col("rot_0", "rot_1", "rot_2", "rot_3"),
        "log_scales": col("scale_0", "scale_1"),
        "opacity_logits": data["opacity"].astype(np.float64),
        "sh_dc": col("f_dc_0", "f_dc_1", "f_dc_2"),
        "sh_rest": col(*rest).reshape(n, 3, k).transpose(0, 2, 1),
    }
    for name, a in arrays.items():
        if not np.isfinite(a).all():
            raise StageError(STAGE, f"PLY holds non-finite values in {name}", path)
    if n and (np.linalg.norm(arrays["quats"], axis=1) == 0).any():
        raise StageError(STAGE, "PLY holds zero-length quaternions (rot_0..3)", path)
    oid = data["object_id"].astype(np.int64) if "object_id" in names else np.zeros(n, np.int64)
    t = {k_: torch.as_tensor(np.ascontiguousarray(v), dtype=dtype) for k_, v in arrays.items()}
    return Gaussians(**t, object_id=torch.as_tensor(oid))
