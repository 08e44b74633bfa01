"""Layered rendering of simulated futures: Gaussians for the scene, pybullet for the gripper.

A future is composited, per pixel by depth, from

* the **static layer**: the background's Gaussians and those of objects that never move, rendered
  once per view and image size (static means static: it is cached for the renderer's lifetime);
* one **part layer** per movable object (or link of an articulated object): its Gaussians, in the
  part's own frame, transformed to the part's simulated pose and rendered inside the part's image
  box only. A part that has not moved from the rollout's start state (:meth:`begin_state`) reuses
  its start-state layer, so a candidate re-renders only the objects it moved;
* the **gripper layer**: hand and fingers drawn by pybullet's TinyRenderer with everything else
  hidden (the arm is simulated, not drawn), with its depth buffer, inside the projected bounding
  boxes of their visual meshes (TinyRenderer's time is about 1.5 ms for the hand's 7,000
  triangles plus a share per pixel it fills).

The moved parts and the compositing are the per-candidate work besides the gripper. With the
numba backend a moved part is projected in numpy from float64 arrays prepared once
(:class:`PartArrays`) and rasterized by :func:`pwtf.splat.render.raster_projected`, and layers
are composited by compiled loops (:func:`over_into`, :func:`to_image`) that give the numpy
formulas' float32 results bit for bit.

:meth:`LayeredRenderer.full` renders the same scene in one pass (every Gaussian at its current
pose, then the gripper) — the reference the layered result is compared with.

Where the Gaussians come from (:func:`scene_splats`): the twin's ``background_gaussians`` (table
frame), each object's ``gaussians`` (object-local = the URDF base frame) and, for a jointed object,
each child link's ``link_gaussians`` (that link's URDF frame: a pressed key's Gaussians move with
the key, its keyboard's stay). Where a twin has none
(the ground-truth twin), they are sampled from the object's visual meshes (texture colours, face
normals, spacing from :class:`LayeredConfig`); :attr:`SceneSplats.source` says which.

The renderer is a picklable callable ``(tw, view, size) -> uint8 (size, size, 3)``, usable as the
planner's ``render_fn`` in worker processes; the rollout runner calls :meth:`begin_state` when it
loads a new start state and merges :attr:`last_timings` into each rollout's timings.
"""

from __future__ import annotations

import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pybullet as p
import torch

from pwtf.geometry import pybullet_projection_matrix, pybullet_view_matrix
from pwtf.schemas import View
from pwtf.sim.render import scaled_K

NEAR, FAR = 0.02, 5.0


@dataclass
class LayeredConfig:
    """How futures are rendered in layers."""

    background_spacing_m: float = 0.004
    """Surface sample spacing for Gaussians sampled from static meshes (no splats in the twin)."""
    object_spacing_m: float = 0.002
    """Surface sample spacing for Gaussians sampled from movable objects' meshes."""
    scale_factor: float = 1.3
    """Sampled surfels' radius = this x the mean distance to their 3 nearest neighbours."""
    opacity: float = 0.95
    """Opacity of sampled surfels."""
    background: tuple[float, float, float] = (1.0, 1.0, 1.0)
    """Colour where nothing is drawn (TinyRenderer's clear colour is near white too)."""
    move_tol_m: float = 2e-4
    """A part moved farther than this (or turned more than ``move_tol_rad``) is re-rendered."""
    move_tol_rad: float = 2e-3
    backend: str = "numba"
    """pwtf.splat.render backend: 'numba' (CPU; moved parts projected in numpy, see the module
    doc), 'torch' or 'gsplat' (CUDA)."""
    max_gaussians_per_mesh: int = 60000
    """Cap on the surfels sampled from one static mesh."""
    max_gaussians_per_part: int = 15000
    """Cap on the surfels sampled for one movable part (its spacing grows to fit): a moved part is
    re-rendered per candidate."""


@dataclass
class Part:
    """A rigid set of Gaussians attached to one link of one body."""

    name: str
    body: int
    link: int
    """-1 = the base (URDF base frame), else the joint index of the child link."""
    gaussians: object
    """pwtf.splat.Gaussians in the link's frame."""


@dataclass
class SceneSplats:
    static: object
    """Gaussians of everything that never moves, table frame (None if empty)."""
    parts: list[Part] = field(default_factory=list)
    source: str = "twin"
    """'twin' (the twin's splats), 'mesh_samples' (sampled from its meshes) or 'mixed'."""

    def count(self) -> dict[str, int]:
        return {"static": 0 if self.static is None else len(self.static)} | {
            p_.name: len(p_.gaussians) for p_ in self.parts
        }


# ----------------------------------------------------------------------------- Gaussians


def _pose_matrix(pos, quat) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.array(p.getMatrixFromQuaternion(list(quat))).reshape(3, 3)
    T[:3, 3] = pos
    return T


def _rpy_matrix(rpy) -> np.ndarray:
    return np.array(p.getMatrixFromQuaternion(p.getQuaternionFromEuler(list(rpy)))).reshape(3, 3)


def part_pose(client: int, body: int, link: int) -> np.ndarray:
    """4x4 world pose of the URDF frame of ``link`` (-1 = base)."""
    if link < 0:
        from pwtf.tasks.state import base_pose

        pos, quat = base_pose(client, body)
    else:
        s = p.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=client)
        pos, quat = s[4], s[5]
    return _pose_matrix(pos, quat)


def _urdf_visuals(urdf: Path) -> dict[str, list[tuple[np.ndarray, object]]]:
    """Link name -> [(4x4 visual origin in the link frame, trimesh mesh)] from a URDF file."""
    import trimesh

    out: dict[str, list] = {}
    root = ET.parse(urdf).getroot()
    for link in root.findall("link"):
        items = []
        for vis in link.findall("visual"):
            T = np.eye(4)
            org = vis.find("origin")
            if org is not None:
                T[:3, 3] = [float(v) for v in org.get("xyz", "0 0 0").split()]
                T[:3, :3] = _rpy_matrix([float(v) for v in org.get("rpy", "0 0 0").split()])
            geom = vis.find("geometry")
            mesh = None
            if geom is not None and geom.find("mesh") is not None:
                m = geom.find("mesh")
                path = (urdf.parent / m.get("filename", "")).resolve()
                if path.is_file():
                    mesh = trimesh.load(path, force="mesh", process=False)
                    scale = [float(v) for v in m.get("scale", "1 1 1").split()]
                    mesh.apply_scale(scale)
            elif geom is not None and geom.find("box") is not None:
                size = [float(v) for v in geom.find("box").get("size").split()]
                mesh = trimesh.creation.box(size)
                rgba = vis.find("material/color")
                rgb = [float(v) for v in rgba.get("rgba").split()[:3]] if rgba is not None else [0.7] * 3
                mesh.visual.vertex_colors = np.array([*np.array(rgb) * 255, 255], np.uint8)
            if mesh is not None and len(mesh.faces):
                items.append((T, mesh))
        out[link.get("name")] = items
    return out


def sample_mesh_gaussians(meshes, spacing: float, cfg: LayeredConfig, seed: int = 0, cap: int | None = None):
    """Surfels on the surfaces of ``meshes`` [(4x4 transform, trimesh)], tangent to the faces,
    coloured from the texture or vertex colours, at most ``cap`` in all; None when there is no
    surface."""
    import trimesh

    from pwtf.splat import from_points

    cap = cap or cfg.max_gaussians_per_mesh * max(1, len(meshes))
    area = sum(m.area for _, m in meshes)
    spacing = max(spacing, float(np.sqrt(area / cap))) if area > 0 else spacing
    pts, cols, nrm = [], [], []
    for k, (T, mesh) in enumerate(meshes):
        n = int(np.clip(mesh.area / spacing**2, 16, cfg.max_gaussians_per_mesh))
        try:
            x, fi, c = trimesh.sample.sample_surface(mesh, n, sample_color=True, seed=seed + k)
        except Exception:  # noqa: BLE001 - meshes without usable colours: sample grey
            x, fi = trimesh.sample.sample_surface(mesh, n, seed=seed + k)
            c = None
        if c is None and getattr(mesh.visual, "kind", None) == "vertex":
            c = mesh.visual.vertex_colors[mesh.faces[fi]][..., :3].mean(1)  # the face's mean colour
        c = np.full((len(x), 3), 160, np.uint8) if c is None else np.asarray(c)[:, :3].astype(np.uint8)
        pts.append(x @ T[:3, :3].T + T[:3, 3])
        nrm.append(mesh.face_normals[fi] @ T[:3, :3].T)
        cols.append(c)
    if not pts:
        return None
    return from_points(
        np.concatenate(pts),
        np.concatenate(cols),
        normals=np.concatenate(nrm),
        opacity=cfg.opacity,
        scale_factor=cfg.scale_factor,
        seed=seed,
    )


def _transformed(g, T: np.ndarray):
    return g.transformed(torch.as_tensor(T, dtype=g.means.dtype))


def scene_splats(tw, cfg: LayeredConfig | None = None) -> SceneSplats:
    """The twin's Gaussians split into the static layer and movable parts (see the module doc)."""
    from pwtf.splat import Gaussians, read_ply

    cfg = cfg or LayeredConfig()
    twin, base = tw.twin, tw.path.parent
    cid = tw.client
    static = []
    parts: list[Part] = []
    used = set()
    if twin.background_gaussians:
        static.append(read_ply(base / twin.background_gaussians))
        used.add("twin")
    elif twin.background_urdf and "background" in tw.bodies:
        meshes = [m for ms in _urdf_visuals(base / twin.background_urdf).values() for m in ms]
        g = sample_mesh_gaussians(meshes, cfg.background_spacing_m, cfg, seed=7) if meshes else None
        if g is not None:
            static.append(_transformed(g, part_pose(cid, tw.bodies["background"], -1)))
            used.add("mesh_samples")
    for o in twin.objects:
        body = tw.bodies[o.name]
        n_links = p.getNumJoints(body, physicsClientId=cid)
        moving = o.movable or n_links > 0
        link_index = {-1: p.getBodyInfo(body, physicsClientId=cid)[0].decode()}
        for j in range(n_links):
            link_index[j] = p.getJointInfo(body, j, physicsClientId=cid)[12].decode()
        # The twin's own Gaussians where every link has its own (a twin without ``link_gaussians``
        # keeps a jointed part's Gaussians on the base: its meshes are sampled instead).
        if o.gaussians and all(link_index[j] in o.link_gaussians for j in range(n_links)):
            used.add("twin")
            for link, lname in link_index.items():
                g = read_ply(base / (o.gaussians if link < 0 else o.link_gaussians[lname]))
                if len(g) == 0:
                    continue
                if moving and (o.movable or link >= 0):
                    parts.append(Part(o.name if link < 0 else f"{o.name}/{lname}", body, link, g))
                else:
                    static.append(_transformed(g, part_pose(cid, body, link)))
            continue
        used.add("mesh_samples")
        visuals = _urdf_visuals(base / o.urdf)
        for link, lname in link_index.items():
            meshes = visuals.get(lname, [])
            if not meshes:
                continue
            part = moving and (o.movable or link >= 0)
            spacing = cfg.object_spacing_m if moving else cfg.background_spacing_m
            cap = cfg.max_gaussians_per_part if part else None
            g = sample_mesh_gaussians(meshes, spacing, cfg, seed=body * 101 + link + 1, cap=cap)
            if g is None:
                continue
            if part:
                parts.append(Part(o.name if link < 0 else f"{o.name}/{lname}", body, link, g))
            else:
                static.append(_transformed(g, part_pose(cid, body, link)))
    src = "mixed" if len(used) > 1 else (used.pop() if used else "mesh_samples")
    return SceneSplats(Gaussians.cat(static) if static else None, parts, src)


# ----------------------------------------------------------------------------- layers


@dataclass
class Layer:
    """Premultiplied colour (H,W,3), alpha (H,W), depth (H,W; inf where empty) of a window
    ``(y0, x0)`` of the image."""

    rgb: np.ndarray
    alpha: np.ndarray
    depth: np.ndarray
    y0: int = 0
    x0: int = 0


class PartArrays:
    """A part's Gaussians as float64 numpy arrays in the part's frame, for projecting the part at
    many poses without torch (a moved part is re-rendered per candidate; for the few hundred
    surfels of a reconstructed object, torch's per-call overhead was most of that render)."""

    def __init__(self, g):
        with torch.no_grad():
            self.means = g.means.detach().double().numpy().copy()
            self.rot = g.rotations.detach().double().numpy().copy()
            self.scales = g.scales.detach().double().numpy().copy()
            self.opacities = np.ascontiguousarray(g.opacities.detach().double().numpy())
            self.max_scale = float(np.exp(g.log_scales.detach().double().numpy().max())) if len(g) else 0.0
            # Degree-0 colour does not depend on the view: once. Higher degrees per projection.
            self.colors = (
                np.ascontiguousarray(g.colors().detach().double().numpy()) if g.sh_degree == 0 else None
            )
        self._g = g

    def __len__(self) -> int:
        return len(self.means)

    def project(self, T: np.ndarray, K: np.ndarray, c2w: np.ndarray) -> tuple[dict, np.ndarray]:
        """The part at world pose ``T`` (4x4) seen by camera ``K``, ``c2w``: the projected arrays
        :func:`pwtf.splat.render.raster_projected` takes (the same quantities as
        :func:`pwtf.splat.render.project` of the transformed Gaussians, in float64), and the
        surfels' world positions."""
        R, t = T[:3, :3], T[:3, 3]
        means = self.means @ R.T + t
        rot = np.einsum("ij,njk->nik", R, self.rot)
        R_cw, cam = c2w[:3, :3], c2w[:3, 3]
        a_u = (rot[:, :, 0] @ R_cw) * self.scales[:, 0:1]
        a_v = (rot[:, :, 1] @ R_cw) * self.scales[:, 1:2]
        view = means - cam
        p_c = view @ R_cw
        M = np.stack([a_u, a_v, p_c], axis=-1)
        Tm = np.ascontiguousarray(np.einsum("ij,njk->nik", K, M))
        depths = np.ascontiguousarray(Tm[:, 2, 2])
        means2d = np.ascontiguousarray(Tm[:, :2, 2] / np.maximum(depths, 1e-12)[:, None])
        n = rot[:, :, 2]
        n = np.ascontiguousarray(np.where(((n * view).sum(-1) > 0)[:, None], -n, n))
        if self.colors is not None:
            colors = self.colors
        else:
            dirs = view / np.maximum(np.linalg.norm(view, axis=-1, keepdims=True), 1e-12)
            with torch.no_grad():
                c = self._g.colors(torch.as_tensor(dirs, dtype=self._g.dtype))
            colors = np.ascontiguousarray(c.double().numpy())
        arrays = dict(
            T=Tm, means2d=means2d, depths=depths, opacities=self.opacities, colors=colors, normals=n
        )
        return arrays, means


def _window_of(means: np.ndarray, max_scale: float, K, c2w, size: int, margin: float = 3.0):
    """:func:`_window` from surfel world positions and the largest surfel scale."""
    w2c = np.linalg.inv(np.asarray(c2w, float))
    xc = means @ w2c[:3, :3].T + w2c[:3, 3]
    front = xc[:, 2] > NEAR
    if not front.any():
        return (0, 0, 0, 0)
    xc = xc[front]
    uv = xc[:, :2] / xc[:, 2:3] * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
    r = margin * max_scale * K[0, 0] / xc[:, 2].min() + 2
    x0, y0 = np.floor(uv.min(0) - r).astype(int)
    x1, y1 = np.ceil(uv.max(0) + r).astype(int)
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, size), min(y1, size)
    return (int(y0), int(x0), int(y1 - y0), int(x1 - x0))


def part_layer_numpy(pa: PartArrays, T: np.ndarray, K, c2w, size: int) -> Layer | None:
    """A moved part's layer (its Gaussians at world pose ``T``, inside the part's image box) by
    the numba rasterizer on arrays projected in numpy: the same image as ``_splat_layer`` of the
    transformed Gaussians with the numba backend, to float rounding (float64 throughout instead
    of float32 before the rasterizer)."""
    from pwtf.splat.render import raster_projected

    if len(pa) == 0:
        return None
    K = np.asarray(K, float)
    c2w = np.asarray(c2w, float)
    means = pa.means @ T[:3, :3].T + T[:3, 3]
    y0, x0, h, w = _window_of(means, pa.max_scale, K, c2w, size)
    if h <= 0 or w <= 0:
        return None
    Kc = K.copy()
    Kc[0, 2] -= x0
    Kc[1, 2] -= y0
    arrays, _ = pa.project(T, Kc, c2w)
    out = raster_projected(arrays, w, h, NEAR, FAR)
    alpha = out[..., 3].astype(np.float32)
    depth = np.where(alpha > 1e-3, out[..., 4].astype(np.float32), np.inf).astype(np.float32)
    return Layer(out[..., :3].astype(np.float32), alpha, depth, y0, x0)


def _splat_layer(g, K, c2w, size: int, backend: str, window=None) -> Layer | None:
    from pwtf.splat import render

    if g is None or len(g) == 0:
        return None
    y0, x0, h, w = window if window is not None else (0, 0, size, size)
    if h <= 0 or w <= 0:
        return None
    Kc = K.copy()
    Kc[0, 2] -= x0
    Kc[1, 2] -= y0
    out = render(g, Kc, c2w, w, h, backend=backend, background=(0.0, 0.0, 0.0), near=NEAR, far=FAR)
    alpha = out.alpha.numpy().astype(np.float32)
    depth = out.depth.numpy().astype(np.float32)
    depth = np.where(alpha > 1e-3, depth, np.inf).astype(np.float32)
    return Layer(out.rgb.numpy().astype(np.float32), alpha, depth, y0, x0)


def _window(g, K, c2w, size: int, margin: float = 3.0) -> tuple[int, int, int, int]:
    """Image box (y0, x0, h, w) that holds every surfel of ``g`` (3 sigma + 2 px)."""
    means = g.means.detach().numpy().astype(np.float64)
    max_scale = float(np.exp(g.log_scales.detach().numpy().max()))
    return _window_of(means, max_scale, K, c2w, size, margin)


def hide_all_but_gripper(tw) -> None:
    """Every body except the robot's hand and fingers made invisible (visual only; physics
    unchanged), for the gripper layer."""
    if getattr(tw, "_only_gripper", False):
        return
    cid, robot = tw.client, tw.robot.body
    for b in range(p.getNumBodies(physicsClientId=cid)):
        body = p.getBodyUniqueId(b, physicsClientId=cid)
        links = range(-1, p.getNumJoints(body, physicsClientId=cid))
        for link in links:
            if body == robot and link >= 8:
                continue
            p.changeVisualShape(body, link, rgbaColor=[1, 1, 1, 0], physicsClientId=cid)
    tw._only_gripper = True
    tw._arm_hidden = True


GRIPPER_LINKS = (8, 9, 10)
"""The Panda's hand and fingers: the links the gripper layer draws."""


def _gripper_corners(tw) -> dict[int, np.ndarray]:
    """Link -> (8, 3) corners of its visual meshes' bounding box in the link's URDF frame,
    inflated by 1 cm (cached on the world)."""
    cached = getattr(tw, "_gripper_corners", None)
    if cached is not None:
        return cached
    import trimesh

    out: dict[int, np.ndarray] = {}
    for v in p.getVisualShapeData(tw.robot.body, physicsClientId=tw.client):
        link, path = v[1], v[4].decode()
        if link not in GRIPPER_LINKS or not path or not Path(path).is_file():
            continue
        verts = np.asarray(trimesh.load(path, force="mesh", process=False).vertices, float) * np.asarray(v[3])
        R = np.array(p.getMatrixFromQuaternion(v[6])).reshape(3, 3)
        verts = verts @ R.T + np.asarray(v[5])
        lo, hi = verts.min(0) - 0.01, verts.max(0) + 0.01
        box = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        out[link] = np.concatenate([out[link], box]) if link in out else box
    tw._gripper_corners = out
    return out


def _gripper_window(tw, K, c2w, size: int, radius_m: float = 0.13) -> tuple[int, int, int, int]:
    """Image box (y0, x0, h, w) around the hand and fingers: the projected corners of their
    visual meshes' bounding boxes (+1 cm, +2 px); where a mesh is not found, a sphere of
    ``radius_m`` around each link. About a sixth of the sphere box's pixels, and TinyRenderer's
    time grows with the pixels it fills."""
    cid, body = tw.client, tw.robot.body
    corners = _gripper_corners(tw)
    pts, spheres = [], []
    for j in GRIPPER_LINKS:
        s = p.getLinkState(body, j, physicsClientId=cid)
        if j in corners:
            R = np.array(p.getMatrixFromQuaternion(s[5])).reshape(3, 3)
            pts.append(corners[j] @ R.T + np.asarray(s[4]))
        else:
            spheres.append(np.asarray(s[4]))
    if spheres or not pts:  # no mesh to bound: the sphere box of the original links
        spheres += [np.asarray(p.getLinkState(body, 11, physicsClientId=cid)[4])]
        return _sphere_window(np.array(spheres + [q for b in pts for q in b]), K, c2w, size, radius_m)
    w2c = np.linalg.inv(np.asarray(c2w, float))
    xc = np.concatenate(pts) @ w2c[:3, :3].T + w2c[:3, 3]
    if (xc[:, 2] <= NEAR).any():
        return (0, 0, size, size)  # reaching behind the camera: the whole image
    uv = xc[:, :2] / xc[:, 2:3] * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
    x0, y0 = np.floor(uv.min(0) - 2).astype(int)
    x1, y1 = np.ceil(uv.max(0) + 2).astype(int)
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, size), min(y1, size)
    return (int(y0), int(x0), int(max(y1 - y0, 0)), int(max(x1 - x0, 0)))


def _sphere_window(pts: np.ndarray, K, c2w, size: int, radius_m: float) -> tuple[int, int, int, int]:
    """Image box (y0, x0, h, w) holding spheres of ``radius_m`` around ``pts`` (N, 3)."""
    w2c = np.linalg.inv(np.asarray(c2w, float))
    xc = pts @ w2c[:3, :3].T + w2c[:3, 3]
    if (xc[:, 2] <= NEAR + radius_m).any():
        return (0, 0, size, size)  # close to the camera: the whole image
    uv = xc[:, :2] / xc[:, 2:3] * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
    r = radius_m * K[0, 0] / xc[:, 2].min() + 2
    x0, y0 = np.floor(uv.min(0) - r).astype(int)
    x1, y1 = np.ceil(uv.max(0) + r).astype(int)
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, size), min(y1, size)
    return (int(y0), int(x0), int(max(y1 - y0, 0)), int(max(x1 - x0, 0)))


def gripper_layer(tw, view: View, size: int, crop: bool = True) -> Layer | None:
    """Hand and fingers by TinyRenderer (everything else hidden), with metric depth from its depth
    buffer; drawn only inside the gripper's image box when ``crop``."""
    hide_all_but_gripper(tw)
    K = scaled_K(view, size, size)
    c2w = np.array(view.c2w)
    y0, x0, h, w = _gripper_window(tw, K, c2w, size) if crop else (0, 0, size, size)
    if h <= 0 or w <= 0:
        return None
    Kc = K.copy()
    Kc[0, 2] -= x0
    Kc[1, 2] -= y0
    _, _, rgba, zbuf, seg = p.getCameraImage(
        w,
        h,
        viewMatrix=pybullet_view_matrix(c2w),
        projectionMatrix=pybullet_projection_matrix(Kc, w, h, near=NEAR, far=FAR),
        renderer=p.ER_TINY_RENDERER,
        shadow=0,
        physicsClientId=tw.client,
    )
    mask = np.asarray(seg).reshape(h, w) == tw.robot.body
    zb = np.asarray(zbuf, np.float32).reshape(h, w)
    depth = FAR * NEAR / (FAR - (FAR - NEAR) * zb)
    rgb = np.asarray(rgba, np.uint8).reshape(h, w, 4)[..., :3].astype(np.float32) / 255.0
    a = mask.astype(np.float32)
    return Layer(rgb * a[..., None], a, np.where(mask, depth, np.inf).astype(np.float32), y0, x0)


def merge(layers: list[Layer], window: tuple[int, int, int, int]) -> Layer:
    """Front-to-back 'over' of the layers by per-pixel depth inside ``window`` (y0, x0, h, w):
    premultiplied colour, total alpha, and the front-most surface's depth."""
    y0, x0, h, w = window
    L = len(layers)
    rgb = np.zeros((L, h, w, 3), np.float32)
    alpha = np.zeros((L, h, w), np.float32)
    depth = np.full((L, h, w), np.inf, np.float32)
    for k, ly in enumerate(layers):
        lh, lw = ly.alpha.shape
        a0, b0 = max(ly.y0, y0), max(ly.x0, x0)
        a1, b1 = min(ly.y0 + lh, y0 + h), min(ly.x0 + lw, x0 + w)
        if a1 <= a0 or b1 <= b0:
            continue
        src = (slice(a0 - ly.y0, a1 - ly.y0), slice(b0 - ly.x0, b1 - ly.x0))
        dst = (k, slice(a0 - y0, a1 - y0), slice(b0 - x0, b1 - x0))
        rgb[dst], alpha[dst], depth[dst] = ly.rgb[src], ly.alpha[src], ly.depth[src]
    if L == 1:
        return Layer(rgb[0], alpha[0], depth[0], y0, x0)
    order = np.argsort(depth, axis=0)
    rgb = np.take_along_axis(rgb, order[..., None], 0)
    alpha = np.take_along_axis(alpha, order, 0)
    depth = np.take_along_axis(depth, order, 0)
    trans = np.cumprod(np.concatenate([np.ones((1, h, w), np.float32), 1 - alpha[:-1]]), 0)
    out = (rgb * trans[..., None]).sum(0)
    total = 1 - trans[-1] * (1 - alpha[-1])
    return Layer(out, total, depth[0], y0, x0)


def _crop(layer: Layer, window) -> Layer:
    """A copy of the part of a full-image layer inside ``window`` (y0, x0, h, w)."""
    y0, x0, h, w = window
    sl = (slice(y0, y0 + h), slice(x0, x0 + w))
    return Layer(layer.rgb[sl].copy(), layer.alpha[sl].copy(), layer.depth[sl].copy(), y0, x0)


def _overlap(acc: Layer, ly: Layer):
    """Row/column bounds (a0, a1, b0, b1) of the image region where ``ly`` and ``acc`` overlap,
    or None."""
    lh, lw = ly.alpha.shape
    ah, aw = acc.alpha.shape
    a0, b0 = max(ly.y0, acc.y0), max(ly.x0, acc.x0)
    a1, b1 = min(ly.y0 + lh, acc.y0 + ah), min(ly.x0 + lw, acc.x0 + aw)
    if a1 <= a0 or b1 <= b0:
        return None
    return a0, a1, b0, b1


def over_into_numpy(acc: Layer, ly: Layer) -> None:
    """:func:`over_into` in numpy array operations (the reference the compiled loop matches bit
    for bit; used where numba is missing)."""
    box = _overlap(acc, ly)
    if box is None:
        return
    a0, a1, b0, b1 = box
    s = (slice(a0 - ly.y0, a1 - ly.y0), slice(b0 - ly.x0, b1 - ly.x0))
    d = (slice(a0 - acc.y0, a1 - acc.y0), slice(b0 - acc.x0, b1 - acc.x0))
    rgb_a, al_a, dp_a = acc.rgb[d], acc.alpha[d], acc.depth[d]
    rgb_b, al_b, dp_b = ly.rgb[s], ly.alpha[s], ly.depth[s]
    front = dp_b < dp_a
    fa = np.where(front, al_b, al_a)
    f3 = front[..., None]
    acc.rgb[d] = np.where(f3, rgb_b, rgb_a) + (1 - fa)[..., None] * np.where(f3, rgb_a, rgb_b)
    acc.alpha[d] = 1 - (1 - al_a) * (1 - al_b)
    acc.depth[d] = np.minimum(dp_a, dp_b)


def to_image_numpy(layer: Layer, background) -> np.ndarray:
    """:func:`to_image` in numpy array operations (the reference of the compiled loop)."""
    out = layer.rgb + (1 - layer.alpha[..., None]) * np.asarray(background, np.float32)
    return (np.clip(out, 0, 1) * 255 + 0.5).astype(np.uint8)


_kernels = None


def _composite_kernels():
    """(over, to_image) compiled loops, or None without numba. Same float32 operations in the
    same order as the numpy versions, so the same bits (no fastmath: no fused multiply-adds)."""
    global _kernels
    if _kernels is not None:
        return _kernels or None
    try:
        import numba as nb
    except ImportError:  # pragma: no cover - numba is a dependency; the numpy path is the fallback
        _kernels = ()
        return None

    @nb.njit(cache=True)
    def over(rgb_a, al_a, dp_a, rgb_b, al_b, dp_b, ay, ax, by, bx, h, w):
        one = np.float32(1.0)
        for i in range(h):
            for j in range(w):
                da, db = dp_a[ay + i, ax + j], dp_b[by + i, bx + j]
                aa, ab = al_a[ay + i, ax + j], al_b[by + i, bx + j]
                if db < da:
                    wb = one - ab
                    for c in range(3):
                        rgb_a[ay + i, ax + j, c] = rgb_b[by + i, bx + j, c] + wb * rgb_a[ay + i, ax + j, c]
                else:
                    wa = one - aa
                    for c in range(3):
                        rgb_a[ay + i, ax + j, c] = rgb_a[ay + i, ax + j, c] + wa * rgb_b[by + i, bx + j, c]
                al_a[ay + i, ax + j] = one - (one - aa) * (one - ab)
                dp_a[ay + i, ax + j] = min(da, db)

    @nb.njit(cache=True)
    def image(rgb, alpha, bg, out, oy, ox):
        one, zero = np.float32(1.0), np.float32(0.0)
        k, half = np.float32(255.0), np.float32(0.5)
        h, w = alpha.shape
        for i in range(h):
            for j in range(w):
                t = one - alpha[i, j]
                for c in range(3):
                    v = rgb[i, j, c] + t * bg[c]
                    v = min(max(v, zero), one)
                    out[oy + i, ox + j, c] = np.uint8(v * k + half)

    _kernels = (over, image)
    return _kernels


def _f32(a: np.ndarray) -> bool:
    return a.dtype == np.float32


def over_into(acc: Layer, ly: Layer) -> None:
    """Composite ``ly`` into ``acc`` (in place) where they overlap: per pixel the nearer one goes
    over the farther one; the result keeps the nearer depth. Cheaper than :func:`merge` for one
    thin layer at a time (exact unless surfaces of the two layers interleave within a pixel).
    A compiled loop over the overlap (float32 layers), else :func:`over_into_numpy`."""
    k = _composite_kernels()
    arrays = (acc.rgb, acc.alpha, acc.depth, ly.rgb, ly.alpha, ly.depth)
    if k is None or not all(_f32(a) for a in arrays):
        return over_into_numpy(acc, ly)
    box = _overlap(acc, ly)
    if box is None:
        return
    a0, a1, b0, b1 = box
    k[0](*arrays, a0 - acc.y0, b0 - acc.x0, a0 - ly.y0, b0 - ly.x0, a1 - a0, b1 - b0)


def to_image(layer: Layer, background, out: np.ndarray | None = None) -> np.ndarray:
    """uint8 RGB of a merged layer over the background colour; written into ``out`` (an image
    holding the layer's window at (y0, x0)) when given, else a new array of the layer's size."""
    k = _composite_kernels()
    bg = np.asarray(background, np.float32)
    if k is None or not (_f32(layer.rgb) and _f32(layer.alpha)):
        img = to_image_numpy(layer, bg)
        if out is None:
            return img
        h, w = layer.alpha.shape
        out[layer.y0 : layer.y0 + h, layer.x0 : layer.x0 + w] = img
        return out
    if out is None:
        h, w = layer.alpha.shape
        res = np.empty((h, w, 3), np.uint8)
        k[1](layer.rgb, layer.alpha, bg, res, 0, 0)
        return res
    k[1](layer.rgb, layer.alpha, bg, out, layer.y0, layer.x0)
    return out


def composite(layers: list[Layer], size: int, background) -> np.ndarray:
    """All layers merged by depth over the whole image; uint8 RGB."""
    return to_image(merge(layers, (0, 0, size, size)), background)


def _union(windows) -> tuple[int, int, int, int] | None:
    ws = [w for w in windows if w[2] > 0 and w[3] > 0]
    if not ws:
        return None
    y0, x0 = min(w[0] for w in ws), min(w[1] for w in ws)
    y1, x1 = max(w[0] + w[2] for w in ws), max(w[1] + w[3] for w in ws)
    return (y0, x0, y1 - y0, x1 - x0)


@dataclass
class _WorldState:
    cfg: LayeredConfig
    splats: SceneSplats
    static: dict = field(default_factory=dict)
    ref_poses: list | None = None
    ref_layers: dict = field(default_factory=dict)
    bases: dict = field(default_factory=dict)
    arrays: dict = field(default_factory=dict)
    """id(part) -> its :class:`PartArrays` (the numba backend's moved-part renders)."""


class LayeredRenderer:
    """The planner's future renderer (see the module docstring)."""

    def __init__(self, cfg: LayeredConfig | None = None):
        self.cfg = cfg or LayeredConfig()
        self._init()

    def _init(self) -> None:
        self._st: _WorldState | None = None
        self.last_timings: dict[str, float] = {}
        self.rerendered = 0
        """Parts rendered at a moved pose so far (a part left alone reuses its start layer)."""

    @property
    def splats(self) -> SceneSplats | None:
        """The Gaussians of the world rendered last."""
        return self._st.splats if self._st is not None else None

    def __getstate__(self):
        return {"cfg": self.cfg}

    def __setstate__(self, state):
        self.cfg = state["cfg"]
        self._init()

    def _ensure(self, tw) -> None:
        # Per-world state lives on the world (a renderer may serve several worlds, e.g. the
        # planner's own twin and a serial runner's copy; pybullet reuses client ids).
        st = getattr(tw, "_layered_state", None)
        if st is None or st.cfg is not self.cfg:
            st = _WorldState(self.cfg, scene_splats(tw, self.cfg))
            tw._layered_state = st
        self._st = st

    def begin_state(self, tw) -> None:
        """The world is in a rollout's start state: parts that stay where they are now reuse the
        layer rendered from it."""
        self._ensure(tw)
        self._st.ref_poses = [part_pose(tw.client, pt.body, pt.link) for pt in self.splats.parts]
        self._st.ref_layers = {}
        self._st.bases = {}

    def _static_layer(self, view: View, size: int) -> Layer | None:
        key = (view.name, size)
        if key not in self._st.static:
            K = scaled_K(view, size, size)
            self._st.static[key] = _splat_layer(
                self.splats.static, K, np.array(view.c2w), size, self.cfg.backend
            )
        return self._st.static[key]

    def _part_layer(self, part: Part, T: np.ndarray, K, c2w, size: int) -> Layer | None:
        if self.cfg.backend == "numba":
            pa = self._st.arrays.get(id(part))
            if pa is None:
                pa = self._st.arrays[id(part)] = PartArrays(part.gaussians)
            return part_layer_numpy(pa, T, K, c2w, size)
        g = _transformed(part.gaussians, T)
        return _splat_layer(g, K, c2w, size, self.cfg.backend, _window(g, K, c2w, size))

    def _moved(self, T: np.ndarray, ref: np.ndarray) -> bool:
        dpos = np.linalg.norm(T[:3, 3] - ref[:3, 3])
        c = (np.trace(ref[:3, :3].T @ T[:3, :3]) - 1) / 2
        return dpos > self.cfg.move_tol_m or np.arccos(np.clip(c, -1, 1)) > self.cfg.move_tol_rad

    def _base(self, view: View, size: int, unmoved: tuple[int, ...]):
        """Static layer merged with the start-state layers of the parts in ``unmoved``, as a layer
        and as an image (cached per view, size and set of unmoved parts)."""
        key = (view.name, size, unmoved)
        if key not in self._st.bases:
            K, c2w = scaled_K(view, size, size), np.array(view.c2w)
            layers = [self._static_layer(view, size)]
            for k in unmoved:
                rk = (view.name, size, k)
                if rk not in self._st.ref_layers:
                    part = self.splats.parts[k]
                    self._st.ref_layers[rk] = self._part_layer(part, self._st.ref_poses[k], K, c2w, size)
                layers.append(self._st.ref_layers[rk])
            layers = [ly for ly in layers if ly is not None]
            merged = merge(layers, (0, 0, size, size)) if layers else None
            empty = Layer(
                np.zeros((size, size, 3), np.float32),
                np.zeros((size, size), np.float32),
                np.full((size, size), np.inf, np.float32),
            )
            merged = merged or empty
            self._st.bases[key] = (merged, to_image(merged, self.cfg.background))
        return self._st.bases[key]

    def __call__(self, tw, view: View, size: int = 128) -> np.ndarray:
        self._ensure(tw)
        t = {"render_background": 0.0, "render_objects": 0.0, "render_gripper": 0.0, "composite": 0.0}
        K, c2w = scaled_K(view, size, size), np.array(view.c2w)
        t0 = time.perf_counter()
        unmoved, moved = [], []
        for k, part in enumerate(self.splats.parts):
            T = part_pose(tw.client, part.body, part.link)
            ref = self._st.ref_poses[k] if self._st.ref_poses is not None else None
            if ref is not None and not self._moved(T, ref):
                unmoved.append(k)
            else:
                moved.append((part, T))
        base, base_img = self._base(view, size, tuple(unmoved))
        t["render_background"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        dyn = [self._part_layer(part, T, K, c2w, size) for part, T in moved]
        self.rerendered += len(moved)
        t["render_objects"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        dyn.append(gripper_layer(tw, view, size))
        t["render_gripper"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        dyn = [ly for ly in dyn if ly is not None]
        img = base_img.copy()
        if dyn:
            win = _union([(ly.y0, ly.x0, *ly.alpha.shape) for ly in dyn])
            cur = _crop(base, win)
            for ly in dyn:
                over_into(cur, ly)
            to_image(cur, self.cfg.background, out=img)
        t["composite"] = time.perf_counter() - t0
        self.last_timings = t
        return img

    def full(self, tw, view: View, size: int = 128) -> np.ndarray:
        """Reference: every Gaussian at its current pose in one render, then the gripper."""
        from pwtf.splat import Gaussians

        self._ensure(tw)
        t0 = time.perf_counter()
        K, c2w = scaled_K(view, size, size), np.array(view.c2w)
        gs = [self.splats.static] if self.splats.static is not None else []
        gs += [_transformed(pt.gaussians, part_pose(tw.client, pt.body, pt.link)) for pt in self.splats.parts]
        scene = _splat_layer(Gaussians.cat(gs), K, c2w, size, self.cfg.backend)
        t1 = time.perf_counter()
        grip = gripper_layer(tw, view, size, crop=False)
        t2 = time.perf_counter()
        img = composite([ly for ly in (scene, grip) if ly is not None], size, self.cfg.background)
        self.last_timings = {
            "render_scene": t1 - t0,
            "render_gripper": t2 - t1,
            "composite": time.perf_counter() - t2,
        }
        return img


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    """PSNR in dB between two uint8 images."""
    mse = float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))
    return float("inf") if mse == 0 else 10 * np.log10(255.0**2 / mse)
