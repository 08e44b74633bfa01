"""Procedural meshes with texture coordinates, OBJ/MTL writing and URDF generation.

Textures are mapped with a box-projection atlas: the texture is split into 3 x 2 cells, one per
face direction (+x, -x, +y, -y, +z, -z), and each cell spans the mesh's bounding box once, so no
part of a texture repeats on an object (repeats confuse feature matching).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh


@dataclass
class Box:
    """An axis-aligned box in a link's frame, used for collision and for building meshes."""

    center: tuple[float, float, float]
    """Centre in the link frame, metres."""
    half: tuple[float, float, float]
    """Half extents, metres."""


def boxes_mesh(boxes: list[Box]) -> trimesh.Trimesh:
    """A mesh made of closed boxes (the union of closed surfaces is still watertight)."""
    parts = []
    for b in boxes:
        m = trimesh.creation.box(extents=2 * np.asarray(b.half))
        m.apply_translation(b.center)
        parts.append(m)
    return trimesh.util.concatenate(parts)


def cucumber_mesh(length: float, radius: float, bend: float, squash: float) -> trimesh.Trimesh:
    """A capsule along x, slightly squashed and bent: reads as a cucumber from any side."""
    m = trimesh.creation.capsule(height=length - 2 * radius, radius=radius, count=[24, 24])
    v = m.vertices.copy()
    v = v[:, [2, 0, 1]]  # capsule axis z -> x
    v[:, 2] *= squash
    # Bend in the table plane; keep the centre of the bounding box at the origin.
    v[:, 1] += bend * (v[:, 0] / (length / 2)) ** 2
    m = trimesh.Trimesh(v, m.faces)  # a cyclic axis permutation keeps the winding
    m.fix_normals()
    m.apply_translation(-m.bounds.mean(0))
    return m


def subdivide(mesh: trimesh.Trimesh, max_edge: float) -> trimesh.Trimesh:
    """Split faces until no edge is longer than ``max_edge`` (keeps face normals' directions)."""
    v, f = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, max_edge=max_edge)
    return trimesh.Trimesh(v, f, process=False)


def box_uv(mesh: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-corner positions (F*3,3), uvs (F*3,2) and face normals (F,3) for a box-projection atlas."""
    tri = mesh.vertices[mesh.faces]  # (F,3,3)
    normals = mesh.face_normals
    lo, hi = mesh.bounds
    span = np.maximum(hi - lo, 1e-6)
    axis = np.abs(normals).argmax(1)
    sign = np.take_along_axis(normals, axis[:, None], 1)[:, 0] >= 0
    cell = axis * 2 + (~sign)  # 0..5
    # The two in-plane axes of each projection direction.
    plane = np.array([[1, 2], [0, 2], [0, 1]])[axis]
    uv = np.empty(tri.shape[:2] + (2,))
    for k in range(2):
        ax = plane[:, k]
        coord = np.take_along_axis(tri, ax[:, None, None].repeat(3, 1), 2)[..., 0]
        uv[..., k] = (coord - lo[ax][:, None]) / span[ax][:, None]
    # Small inset so bilinear lookups never bleed across cells.
    uv = 0.01 + 0.98 * uv
    col, row = cell % 3, cell // 3
    uv[..., 0] = (col[:, None] + uv[..., 0]) / 3.0
    uv[..., 1] = (row[:, None] + uv[..., 1]) / 2.0
    return tri.reshape(-1, 3), uv.reshape(-1, 2), normals


def planar_uv(mesh: trimesh.Trimesh, extent: tuple[float, float, float, float]):
    """Top-down mapping: u along x over [x0, x1], v along y over [y0, y1] (image y up)."""
    tri = mesh.vertices[mesh.faces]
    x0, x1, y0, y1 = extent
    uv = np.stack([(tri[..., 0] - x0) / (x1 - x0), (tri[..., 1] - y0) / (y1 - y0)], -1)
    return tri.reshape(-1, 3), np.clip(uv.reshape(-1, 2), 0, 1), mesh.face_normals


def write_obj(path: Path, corners: np.ndarray, uv: np.ndarray, normals: np.ndarray, texture: str) -> None:
    """OBJ + MTL with one textured material; ``texture`` is a file name beside the OBJ."""
    path = Path(path)
    mtl = path.with_suffix(".mtl")
    mtl.write_text(f"newmtl surface\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\nd 1\nillum 1\nmap_Kd {texture}\n")
    nf = len(normals)
    lines = [f"mtllib {mtl.name}", "o surface"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in corners]
    lines += [f"vt {u:.6f} {v:.6f}" for u, v in uv]
    lines += [f"vn {x:.6f} {y:.6f} {z:.6f}" for x, y, z in normals]
    lines.append("usemtl surface")
    for f in range(nf):
        a, b, c = 3 * f + 1, 3 * f + 2, 3 * f + 3
        n = f + 1
        lines.append(f"f {a}/{a}/{n} {b}/{b}/{n} {c}/{c}/{n}")
    path.write_text("\n".join(lines) + "\n")


def box_inertia(half, mass: float = 1.0) -> tuple[float, float, float]:
    """Principal inertia of a solid box."""
    x, y, z = (2 * h for h in half)
    return (mass * (y * y + z * z) / 12, mass * (x * x + z * z) / 12, mass * (x * x + y * y) / 12)


@dataclass
class LinkSpec:
    """One URDF link: a textured visual mesh and collision boxes (or the mesh itself)."""

    name: str
    visual_obj: str
    """OBJ file name, relative to the URDF."""
    collision: list[Box] = field(default_factory=list)
    """Collision boxes; empty means: collide with the visual mesh (its convex hull)."""
    mass: float = 1.0
    """Placeholder: the real mass lives in world.json and is applied at load time."""
    inertia: tuple[float, float, float] = (1e-3, 1e-3, 1e-3)
    rgba: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    visual_only: bool = False
    """No collision at all (the board's printed quad)."""


@dataclass
class JointSpec:
    """A URDF joint from ``parent`` to ``child`` at ``origin`` (parent frame)."""

    name: str
    type: str
    parent: str
    child: str
    origin: tuple[float, float, float]
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    lower: float = 0.0
    upper: float = 0.0
    effort: float = 100.0
    velocity: float = 1.0


def _fmt(v) -> str:
    return " ".join(f"{float(x):.6g}" for x in v)


def _link_xml(link: LinkSpec) -> str:
    ix, iy, iz = link.inertia
    out = [f'  <link name="{link.name}">']
    # Inertial frame at the link origin: pybullet then reports the URDF frame as the base pose.
    out.append(
        f'    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="{link.mass:.6g}"/>'
        f'<inertia ixx="{ix:.6g}" ixy="0" ixz="0" iyy="{iy:.6g}" iyz="0" izz="{iz:.6g}"/></inertial>'
    )
    out.append(
        f'    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><mesh filename="{link.visual_obj}" '
        f'scale="1 1 1"/></geometry><material name="{link.name}_mat"><color rgba="{_fmt(link.rgba)}"/>'
        "</material></visual>"
    )
    if not link.visual_only:
        if link.collision:
            for b in link.collision:
                out.append(
                    f'    <collision><origin xyz="{_fmt(b.center)}" rpy="0 0 0"/><geometry>'
                    f'<box size="{_fmt(2 * np.asarray(b.half))}"/></geometry></collision>'
                )
        else:
            out.append(
                f'    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><mesh filename="'
                f'{link.visual_obj}" scale="1 1 1"/></geometry></collision>'
            )
    out.append("  </link>")
    return "\n".join(out)


def write_urdf(path: Path, robot_name: str, links: list[LinkSpec], joints: list[JointSpec] = ()) -> None:
    parts = [f'<?xml version="1.0"?>\n<robot name="{robot_name}">']
    parts += [_link_xml(link) for link in links]
    for j in joints:
        parts.append(
            f'  <joint name="{j.name}" type="{j.type}"><parent link="{j.parent}"/>'
            f'<child link="{j.child}"/><origin xyz="{_fmt(j.origin)}" rpy="0 0 0"/>'
            f'<axis xyz="{_fmt(j.axis)}"/><limit lower="{j.lower:.6g}" upper="{j.upper:.6g}" '
            f'effort="{j.effort:.6g}" velocity="{j.velocity:.6g}"/></joint>'
        )
    parts.append("</robot>\n")
    Path(path).write_text("\n".join(parts))
