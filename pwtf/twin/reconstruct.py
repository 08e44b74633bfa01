"""The reconstructed twin: segmented scene mesh -> closed object meshes, convex collision hulls,
URDFs, anchored Gaussians and ``twin.json`` that :func:`pwtf.twin.load.load` builds in pybullet.

Per object (from :func:`pwtf.segment.segment`):

* **closed mesh** — the object's part of the TSDF mesh is open where the table hides it. It is
  turned into a solid by ray parity: a voxel is inside when a ray from it straight up (and two
  slightly tilted ones, by majority) crosses the object's surface an odd number of times. The
  solid therefore reaches down to the table plane wherever nothing of the object was seen below
  the surface (the bottom is closed against the table) and stays open where the surface is open
  (a basket's interior). Its voxel boundary, lightly smoothed, is the closed mesh.
* **collision** — convex decomposition of the closed mesh (``coacd`` when installed, else
  pybullet's V-HACD with a relaxed concavity; ``hull`` = one convex hull); a ``static`` object
  collides as its closed mesh itself (a concave triangle mesh: V-HACD's hulls stand proud of it).
* **standing on another object** — (a charger in its power strip) the stander's solid starts at
  the support's top, the support's is filled up to there under it and empty above (a seat), and
  the stander starts just clear of the support's collision mesh (:func:`support_of`,
  :func:`stand_lift`).
* **physics** — mass = solid volume (its convex hull's for a material priced by its enclosed
  volume: a cup) x the object's density: the user's ``materials`` / ``densities`` entry for it
  (:func:`pwtf.twin.materials.estimated_mass`, as the ground-truth twin), else
  :attr:`ReconstructConfig.density`; friction from the config (never read from any ground truth).
* **frame** — the URDF base frame sits at the solid's centre of mass, axes along the table frame;
  the object starts ``clearance_m`` above the table and settles at load.
* **Gaussians** — a Gaussian belongs to the object whose closed mesh is nearest, if that distance is
  below :attr:`ReconstructConfig.gaussian_radius` and smaller than its distance to the background
  mesh; stored in object-local coordinates (``objects/<name>/gaussians.ply``). An object's Gaussians
  nearer one of its jointed parts' closed meshes than its base's go with that part, in the part
  link's frame (``objects/<name>/<link>_gaussians.ply``, twin.json ``link_gaussians``), so they
  follow the joint.
* **named parts** — a static object's user-declared parts (``parts``: the bars of a xylophone, a
  click, a size and a thickness each, :class:`PartRegion`) are cut out of its solid like jointed
  parts, but each becomes its own static body named as the part (``objects/<part>/``, its own hull
  and Gaussians), so contacts are per part.
* **plugs** — a movable object the user says is plugged into another (``plugs``: a charger in its
  power strip, :class:`PlugSpec`) is held where it was seen by a break-away joint to it
  (:class:`pwtf.schemas.BreakableJoint`) that gives way above a guessed pull, as the ground-truth
  twin's plug does above its true one. Without it the twin's charger is a free body resting on
  the strip, so any touch "unplugs" it there.

The background (everything else, with the table patched under the objects) is one static body:
a thick box under the table plane plus the background's parts above the table as a concave mesh.

The reconstruction never reads ground truth; only :func:`object_metrics` (metrics) does.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np
import trimesh
from scipy import ndimage

from pwtf import schemas
from pwtf.io import StageError, atomic_path, write_json
from pwtf.schemas import Pose, RobotSpec, Twin, TwinObject
from pwtf.segment import SegmentConfig, segment
from pwtf.segment.naming import slug
from pwtf.segment.plane import Plane
from pwtf.segment.stage import STAGE as SEG_STAGE
from pwtf.segment.stage import Segmentation, load_mesh, picture
from pwtf.twin.export_gt import GtTwinConfig, standard_views
from pwtf.twin.materials import estimated_mass

STAGE = "twin"


@dataclass
class PartRegion:
    """A named part of an object, **user-supplied**: a click on it, its footprint and how deep it
    reaches below its top (a user measures these; conf/objects/<scene>.yaml). The twin cuts the
    part out of the object's solid: the voxels over its footprint, ``thickness`` deep below the
    footprint's top (:func:`split_parts`).

    As ``twin.build.parts.<part name>`` (one bar of a xylophone) the part becomes its own static
    body named ``<part name>`` (contacts are per body, so a task can ask which bar a stick
    touches); :class:`JointRegion` (``twin.build.joints``) makes it a jointed link instead.

    Lengths in metres, angles in degrees, the table frame throughout (the twin's object frames
    are aligned with it)."""

    object: str = ""
    """The object (a named target or movable object) the part belongs to."""
    point: list[float] = field(default_factory=list)
    """A click on the part (table frame): the centre of its footprint."""
    size: list[float] = field(default_factory=lambda: [0.1, 0.02])
    """Footprint: length along ``yaw_deg`` (or the object's long axis), width across it."""
    yaw_deg: Optional[float] = None  # noqa: UP045 - OmegaConf needs typing.Optional
    """Direction of the footprint's length in the table plane; None: the object's long axis."""
    thickness: float = 0.008
    """How deep the part reaches below its top surface."""

    def validate(self, name: str, what: str = "part") -> None:
        if not self.object:
            raise ValueError(f"twin {what} '{name}': name the object it belongs to (object: ...)")
        if len(self.point) != 3 or len(self.size) != 2 or min(self.size) <= 0:
            raise ValueError(f"twin {what} '{name}': point needs x, y, z and size a positive length, width")
        if self.thickness <= 0:
            raise ValueError(f"twin {what} '{name}': needs thickness > 0")


@dataclass
class JointRegion(PartRegion):
    """A part of an object that moves on a joint (a key, a button, a lid), **user-supplied**:
    conf/objects/<scene>.yaml ``twin.build.joints.<joint name>``. The twin cuts the part out of
    the object's solid like a :class:`PartRegion` and builds it as a child link on this joint,
    with a spring towards ``rest`` like the ground-truth twin's joints (pwtf.synth.world's
    springs); the planner and the task read ``<object>/<joint name>``.

    Lengths in metres, angles in radians (``yaw_deg``: degrees), the table frame throughout."""

    link: str = "part"
    """Name of the part's link (also listed in the object's ``links``)."""
    type: str = "prismatic"
    """'prismatic' or 'revolute'."""
    axis: list[float] = field(default_factory=lambda: [0.0, 0.0, 1.0])
    """Prismatic: direction of positive motion; revolute: the hinge axis."""
    origin: list[float] = field(default_factory=list)
    """Revolute: a point on the hinge axis (empty: the part's centre of mass)."""
    lower: float = -0.004
    """Lower joint limit (prismatic along +z: -travel, the part pressed down)."""
    upper: float = 0.0
    """Upper joint limit."""
    stiffness: float = 200.0
    """Spring towards ``rest`` (N/m or N m/rad); 0: a free joint."""
    damping: float = 1.0
    """Spring damping (N s/m or N m s/rad)."""
    rest: float = 0.0
    """Spring rest position (above ``upper``: a preloaded key)."""

    def validate(self, name: str, what: str = "joint") -> None:
        super().validate(name, what)
        if self.type not in ("prismatic", "revolute"):
            raise ValueError(f"twin joint '{name}': type must be prismatic or revolute, got {self.type!r}")
        if self.lower > self.upper or self.thickness <= 0 or np.linalg.norm(self.axis) == 0:
            raise ValueError(f"twin joint '{name}': needs lower <= upper, thickness > 0, a non-zero axis")


@dataclass
class PlugSpec:
    """A movable object held in another until pulled out (a charger in its power strip's socket),
    **user-supplied**: conf/objects/<scene>.yaml ``twin.build.plugs.<object>``. The twin holds the
    object where the scan saw it by a break-away joint to ``into``; a reconstruction cannot weigh the
    hold, so ``break_force`` is a guess (a wall socket takes roughly 10-40 N to withdraw a plug)."""

    into: str
    """The object it is plugged into (usually static)."""
    break_force: float = 20.0
    """Pull, newtons, above which it comes out. 20 N sits mid-range for sockets; a guess above the
    true hold makes the planner pull harder than needed, one below lets it plan pulls that fail."""
    axis: list[float] = field(default_factory=lambda: [0.0, 0.0, 1.0])
    """Direction of pulling out, table frame (up, out of a socket that faces up); empty: any pull."""

    def validate(self, name: str) -> None:
        if not self.into or self.into == name:
            raise ValueError(f"twin plug '{name}': 'into' must name another object")
        if not self.break_force > 0:
            raise ValueError(f"twin plug '{name}': break_force must be > 0 N, got {self.break_force}")
        if self.axis and (len(self.axis) != 3 or np.linalg.norm(self.axis) == 0):
            raise ValueError(f"twin plug '{name}': axis must be empty or a non-zero 3-vector")


@dataclass
class TwinBuildConfig:
    """How the twin is built from the segmented scene mesh (conf key ``twin.build``). Metres."""

    voxel_m: float = 0.002
    """Voxel edge of the object solids (closed meshes, volumes)."""
    smooth_iterations: int = 5
    """Taubin smoothing passes (shrink + inflate) over the voxel boundary of each solid (0 keeps
    the voxel steps); see :func:`taubin_smooth`."""
    density: float = 900.0
    """kg/m^3: mass = solid volume x density for objects the user names no material or density
    for (the ground-truth twin uses the same guess)."""
    materials: dict[str, str] = field(default_factory=dict)
    """User-supplied: object name -> material (:data:`pwtf.twin.materials.MATERIALS`, e.g. foam,
    wood), whose bulk density replaces ``density`` for that object (conf/objects/<scene>.yaml)."""
    densities: dict[str, float] = field(default_factory=dict)
    """User-supplied: object name -> bulk density, kg/m^3 (wins over ``materials``)."""
    min_mass: float = 0.01
    """Floor on estimated masses, kg."""
    friction: float = 0.9
    """Lateral friction of every object (the paper's 0.9 dynamic friction)."""
    decomposition: str = "auto"
    """'coacd', 'vhacd', 'hull' (one convex hull) or 'auto' (coacd if installed, else vhacd)."""
    coacd_threshold: float = 0.1
    """CoACD concavity threshold (the paper's code uses 0.1)."""
    vhacd_concavity: float = 0.05
    """V-HACD maximum concavity: 0.05 keeps a dozen hulls (the default 0.0025 gives ~60-80)."""
    vhacd_resolution: int = 50_000
    """V-HACD voxels."""
    fit_hulls: bool = False
    """Replace each V-HACD hull by the convex hull of the closed mesh's vertices inside it
    (:func:`fit_hulls`): V-HACD's hulls stand about a voxel of its own proud of the mesh (the
    sponge's 1.2 mm a side). Off by default: with it, full on play_drum's default twins (layouts 0-3,
    seeds 0-1) fell from 7/8 to 3/8 (on _s2 the planner's pinches of the thinner stick handle
    closed on nothing), and the reconstructed meshes themselves run thin where a scan sees little
    (pair_shoes_s0's uppers 2.7-3.6 cm wide against 3.9 true)."""
    static_collision: str = "mesh"
    """Collision of the ``static`` objects (which never move): 'mesh', the closed mesh itself as a
    concave triangle mesh (pybullet allows one on a body of mass 0, like the background's), or
    'hulls', the convex decomposition the movable objects get. V-HACD's hulls stand about a voxel
    proud of the surface (unplug_charger_s0, a TSDF mesh of true depth: the power strip's one hull
    2 mm above its top), so an object resting on a static one started inside it and was pushed
    out at load (the charger: 5.6 mm)."""
    static_collision_faces: int = 1000
    """With ``static_collision: mesh``, the concave collision mesh is decimated (quadric, open3d) to
    at most this many faces (0: the full mesh). A movable object resting in a dense concave mesh is
    slow to simulate: ci unplug_charger_s1's charger on its 49,800-face power strip took 1.0 s of
    CPU per rollout, 29 ms at 1,000 faces, 20 ms at 500, 14 ms on one convex hull. 1,000 keeps the
    seat: the charger test of tests/twin/test_twin_standing.py settles 0.23 mm (1.77 mm at 500)."""
    flat_lift_m: float = 0.0003
    """Flat objects (spills) are drawn this far above the table plane (visual only)."""
    clearance_m: float = 0.001
    """Movable objects start this far above the table (lowest collision point) and settle at load;
    ``static`` ones stay where they were seen."""
    gaussian_radius: float = 0.02
    """A Gaussian farther than this from every object mesh stays in the background. Measured on the
    cucumber_basket test scene (surface samples, 3 mm noise): 0.5 cm loses 13 % of the cucumber's
    Gaussians, 1 / 2 / 6 cm (the paper's) all keep ~96 % of the objects' and ~98 % of the table's,
    since a Gaussian also has to be nearer the object than the background mesh."""
    object_clearance: float = 0.01
    """Background collision faces nearer than this to an object's closed mesh are dropped."""
    table_thickness: float = 0.03
    """Thickness of the background's table box (under the table plane)."""
    table_margin: float = 0.05
    """The table box extends this far beyond the scene mesh's footprint."""
    robot_position: list[float] = field(default_factory=lambda: [0.6, -0.5, 0.0])
    """Franka base position when the caller gives no :class:`~pwtf.schemas.RobotSpec` (scene.json's
    robot takes precedence)."""
    robot_yaw_deg: float = 90.0
    """Franka base yaw for the same case."""
    robot_crop: bool = True
    """Cut the robot out of the captured background (mesh and Gaussians) before the twin is built:
    everything in a vertical cylinder around the robot's mount (``robot_crop_radius_m``), between
    ``robot_crop_min_height_m`` and ``robot_crop_max_height_m`` over the table plane, so the twin
    holds no frozen copy of the arm for the simulated one to collide with. The table itself (below
    the minimum height) stays. Where the robot was hidden from the scan (the synthetic scenes)
    nothing is there and nothing is removed; metrics.json ``robot_crop`` counts what was."""
    robot_crop_radius_m: float = 0.15
    """The Franka's base is about 0.2 m across; its lower links stay within this of the mount."""
    robot_crop_min_height_m: float = 0.02
    """Above the table's TSDF noise: at 1 cm the crop took 8 noise vertices off the ci mesh of
    cucumber_basket_s0, at 2 cm none on any scanned synthetic scene."""
    robot_crop_max_height_m: float = 1.5
    joints: dict[str, JointRegion] = field(default_factory=dict)
    """User-supplied joints where known: joint name -> :class:`JointRegion` (the part of an object
    that moves: the spacebar of a keyboard). Empty: every object is one rigid body."""
    parts: dict[str, PartRegion] = field(default_factory=dict)
    """User-supplied named parts of ``static`` objects: part name -> :class:`PartRegion` (the bars
    of a xylophone). Each is cut out of its object's solid as its own static body of that name,
    with its own collision hull, Gaussians and contacts (``objects/<part name>/``; metrics.json
    ``part_of``). Empty: no object is split into bodies."""
    plugs: dict[str, PlugSpec] = field(default_factory=dict)
    """User-supplied: movable object -> :class:`PlugSpec` (what it is plugged into). Empty: every
    movable object is free."""
    static: list[str] = field(default_factory=list)
    """Named objects that stay put (a drum, a power strip, a keyboard on the desk): static bodies
    in the twin (mass 0). The rest are movable rigid bodies."""
    stand_on_support: bool = True
    """An object standing on something other than the table (a charger plugged into its power
    strip: the scene around its footprint is the strip's top) gets a solid from that height up,
    instead of one reaching through it down to the table (:func:`support_height`). Off: every
    solid reaches the table plane. Measured on unplug_charger_s0 (default profile, a TSDF mesh of
    true depth): charger mass ratio 2.37 -> 0.91, F@5mm 0.47 -> 0.79, IoU 0.36 -> 0.56, centroid
    15.8 -> 5.8 mm, settling 19.7 -> 8.7 mm; no other object of the eight _s0 scenes stands above
    the table, so nothing else changes."""
    support_ring: float = 0.015
    """The scene faces within this of an object's footprint (in the table plane) may be what it
    stands on."""
    support_min_height: float = 0.008
    """A support lower than this over the table plane is the table itself."""
    support_tolerance: float = 0.01
    """A support lies at most this far below where the object's seen surface stops."""
    seat_margin: float = 0.004
    """Above the floor of an object standing on another, the support's solid is emptied this far
    beyond the stander's footprint as well (:func:`solid_from_surface` ``seat_margin``): a TSDF
    rounds the concave corner where they meet into a fillet about one of its voxels wide, which
    the stander's hulls would start inside."""
    skirt_height_m: float = 0.006
    """Columns of an object's solid no taller than this over its floor, outside its tall part and
    within ``skirt_reach_m`` of it, are the TSDF's fillet at the table, not the object, and are
    trimmed (:func:`trim_skirt`; 0: off). Lowest real parts of the benchmark's movable objects: a
    shoe's toe, 12 mm of sole; a drum stick's handle end, about 9 mm."""
    skirt_reach_m: float = 0.008
    """How far beyond an object's tall columns the trimmed skirt reaches: a fillet about one TSDF
    voxel (4 mm at the default profile) beyond the wall, and the sloped part above it."""
    views: GtTwinConfig = field(default_factory=GtTwinConfig)
    """Standard views (front/left/right/top) placement, shared with the ground-truth twin."""

    def validate(self) -> None:
        if self.voxel_m <= 0 or self.density <= 0:
            raise ValueError("twin voxel_m and density must be positive")
        if self.robot_crop_radius_m < 0 or self.robot_crop_min_height_m >= self.robot_crop_max_height_m:
            raise ValueError("twin robot_crop: needs radius >= 0 and min_height < max_height")
        if self.skirt_height_m < 0 or self.skirt_reach_m < 0:
            raise ValueError("twin skirt_height_m and skirt_reach_m must be >= 0")
        if self.static_collision_faces < 0:
            raise ValueError(f"static_collision_faces must be >= 0, not {self.static_collision_faces}")
        if self.static_collision not in ("mesh", "hulls"):
            raise ValueError(f"unknown static_collision {self.static_collision!r} (mesh, hulls)")
        if self.decomposition not in ("auto", "coacd", "vhacd", "hull"):
            raise ValueError(f"unknown decomposition {self.decomposition!r} (auto, coacd, vhacd, hull)")
        from pwtf.twin.materials import validate

        validate(self.materials, self.densities)
        for name, jr in self.joints.items():
            jr.validate(name)
        for name, plug in self.plugs.items():
            plug.validate(name)
            if name in self.static:
                raise ValueError(f"twin plug '{name}': a static object cannot be unplugged")
        for name, pr in self.parts.items():
            pr.validate(name)
            if pr.object not in self.static:
                raise ValueError(
                    f"twin part '{name}': its object '{pr.object}' must be static (twin.build.static) "
                    "to be split into static bodies"
                )
            if name == pr.object or name in self.static or name in self.joints:
                raise ValueError(f"twin part '{name}': the name is already an object's or a joint's")

    def density_of(self, name: str) -> tuple[float, str]:
        """(kg/m^3, source) of object ``name``: the user's density, material, else ``density``."""
        from pwtf.twin.materials import density_of

        return density_of(name, self.density, self.materials, self.densities)


@dataclass
class ReconstructConfig(TwinBuildConfig):
    """:class:`TwinBuildConfig` plus the segmentation it builds on."""

    segment: SegmentConfig = field(default_factory=SegmentConfig)
    """Segmentation (names, proposals, voting); see :class:`pwtf.segment.SegmentConfig`."""


# ----------------------------------------------------------------------------- solids


@dataclass
class Solid:
    """A voxel solid in the plane frame and its closed surface in the table frame."""

    occupancy: np.ndarray
    """(nx, ny, nz) bool, plane frame, voxel centres at origin + (i + 0.5) * voxel."""
    origin: np.ndarray
    voxel: float
    to_world: np.ndarray
    """4x4 plane frame -> table frame."""
    mesh: trimesh.Trimesh

    @property
    def volume(self) -> float:
        return float(self.occupancy.sum()) * self.voxel**3

    def centres_world(self) -> np.ndarray:
        idx = np.argwhere(self.occupancy)
        local = self.origin + (idx + 0.5) * self.voxel
        return local @ self.to_world[:3, :3].T + self.to_world[:3, 3]

    @property
    def centroid(self) -> np.ndarray:
        return self.centres_world().mean(0)


def plane_frame(plane: Plane) -> np.ndarray:
    """4x4 plane frame -> table frame: z along the plane normal, origin on the plane."""
    e1, e2 = plane.basis()
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2] = e1, e2, plane.normal
    T[:3, 3] = -plane.offset * plane.normal
    return T


def _count_up(scene, points: np.ndarray, direction: np.ndarray) -> np.ndarray:
    import open3d.core as o3c

    rays = np.concatenate([points, np.broadcast_to(direction, points.shape)], 1).astype(np.float32)
    return scene.count_intersections(o3c.Tensor(rays)).numpy()


def voxel_surface(occ: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Boundary quads of a voxel set as outward-facing triangles: (corner coords (V,3) int, faces)."""
    occ = np.pad(occ, 1)
    corners, quads = [], []
    for a in range(3):
        b, c = (a + 1) % 3, (a + 2) % 3
        lo = np.take(occ, range(occ.shape[a] - 1), axis=a)
        hi = np.take(occ, range(1, occ.shape[a]), axis=a)
        for sel, flip in ((lo & ~hi, False), (~lo & hi, True)):
            idx = np.argwhere(sel)  # voxel pair (i, i+1) along a: the face at i + 1
            if len(idx) == 0:
                continue
            base = idx.copy()
            base[:, a] += 1
            eb, ec = np.eye(3, dtype=int)[b], np.eye(3, dtype=int)[c]
            q = np.stack([base, base + eb, base + eb + ec, base + ec], 1)  # normal +a (b x c = a)
            if flip:
                q = q[:, ::-1]
            quads.append(q)
    if not quads:
        return np.zeros((0, 3), int), np.zeros((0, 3), int)
    q = np.concatenate(quads)
    flat = q.reshape(-1, 3)
    uniq, inv = np.unique(flat, axis=0, return_inverse=True)
    inv = inv.reshape(-1, 4)
    tris = np.concatenate([inv[:, [0, 1, 2]], inv[:, [0, 2, 3]]])
    corners = uniq - 1  # undo the padding
    return corners, tris


def solid_from_surface(
    surface: trimesh.Trimesh,
    plane: Plane,
    voxel: float,
    smooth: int = 5,
    floor: float = 0.0,
    fill: list | tuple = (),
    seat_margin: float = 0.0,
    skirt: tuple[float, float] = (0.0, 0.0),
) -> Solid:
    """The solid under ``surface`` down to the table plane, by vertical ray parity (see module doc);
    ``skirt``: (height, reach) for :func:`trim_skirt` (height 0: off), for a solid standing on
    the table with nothing on it.
    ``floor`` > 0: down to that height over the plane instead (what the object stands on).
    ``fill``: (points (N,3) table frame, height) pairs: the columns under the points' footprint
    (convex hull in the plane) are solid up to that height and empty above it (the seat of an
    object standing on this one: a power strip's unseen top under its charger is solid, and the
    charger's lower rim, which the split between touching objects may have given to the strip,
    is not part of the strip: the two solids would overlap and push each other apart at load).
    The filled columns stay within the footprint of ``surface`` itself (not under a part of the
    stander that overhangs the support's edge: the charger's cable); the emptied ones reach
    ``seat_margin`` beyond the stander's footprint (the fillet a TSDF rounds into the concave
    corner where the two meet)."""
    import open3d as o3d
    import open3d.core as o3c

    T = plane_frame(plane)
    Tinv = np.linalg.inv(T)
    v = np.asarray(surface.vertices) @ Tinv[:3, :3].T + Tinv[:3, 3]
    lo, hi = v.min(0) - voxel, v.max(0) + voxel
    lo[2] = max(float(floor), 0.0)
    shape = np.maximum(np.ceil((hi - lo) / voxel).astype(int), 1)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3c.Tensor(v.astype(np.float32)), o3c.Tensor(np.asarray(surface.faces, np.uint32)))
    ii = np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), -1).reshape(-1, 3)
    centres = lo + (ii + 0.5) * voxel
    # Irrational offsets keep rays off mesh vertices and edges; three directions vote.
    jitter = voxel * np.array([0.0123, 0.0377, 0.0])
    dirs = [np.array([0.0, 0.0, 1.0]), np.array([0.05, 0.02, 1.0]), np.array([-0.03, -0.05, 1.0])]
    odd = sum((_count_up(scene, centres + jitter, d / np.linalg.norm(d)) % 2 == 1).astype(int) for d in dirs)
    occ = (odd >= 2).reshape(shape)
    for pts, height in fill:
        local = np.asarray(pts, float) @ Tinv[:3, :3].T + Tinv[:3, 3]
        below, above = _fill_columns(centres, shape, local, height, v, seat_margin)
        occ = (occ | below) & ~above
    lab, n = ndimage.label(occ)
    if n > 1:
        occ = lab == (np.bincount(lab.ravel())[1:].argmax() + 1)
    occ = ndimage.binary_fill_holes(occ)
    if skirt[0] > 0 and floor <= 0 and not fill:
        # Not where objects stand on each other: the seat (fill, seat_margin) shapes those
        # solids already, and trimming a plugged charger (unplug_charger, default twins: full
        # 7/10 -> 3/9) loosened it in its seat. (The caller passes no skirt for touching
        # objects either: :func:`touching_objects`.)
        occ = trim_skirt(occ, voxel, *skirt)
    return Solid(occ, lo, voxel, T, solid_mesh(occ, lo, voxel, T, smooth))


def touching_objects(surfaces: list[trimesh.Trimesh], gap: float) -> set[int]:
    """Indices of the ``surfaces`` (segmented object surfaces, table frame) that come within
    ``gap`` of another's: touching objects (a charger in its power strip) keep their skirts
    (:func:`trim_skirt`). Where the split between the two fails (unplug_charger_s1 and _s3 on the
    default profile) the charger seems to stand on the table, and trimming it cost 3 of those
    layouts' 4 trials."""
    out: set[int] = set()
    for j, b in enumerate(surfaces):
        for i, a in enumerate(surfaces):
            if i == j or (i in out and j in out) or not len(a.vertices):
                continue
            if float(_distance(b, np.asarray(a.vertices)).min()) <= gap:
                out |= {i, j}
    return out


def trim_skirt(occ: np.ndarray, voxel: float, height: float, reach: float) -> np.ndarray:
    """``occ`` (x, y, z voxels, z up from the floor) without its skirt: the columns no taller than
    ``height`` outside the footprint of the object's tall columns (at least twice that, holes in
    the footprint filled: a basket's floor stays) and within ``reach`` of it. A TSDF rounds the
    concave corner where an object meets the table into a fillet that the solid fills down to the
    table: on clean_up_s0's default twin the sponge's bottom 3 mm was 11 mm longer and 8 mm wider
    than its middle (which matched the true box), and the convex hull a trapezoid the closing
    fingers squeezed the sponge up and out of. An object no taller than ``height`` anywhere keeps
    everything."""
    filled = np.maximum.accumulate(occ[:, :, ::-1], axis=2)[:, :, ::-1]  # below a voxel, to the floor
    top = filled.sum(axis=2) * voxel  # column top over the floor (0: empty)
    tall = ndimage.binary_fill_holes(top >= 2.0 * height)
    if not tall.any():
        return occ
    near = ndimage.distance_transform_edt(~tall) * voxel <= reach
    skirt = (top > 0) & (top <= height) & ~tall & near
    if not skirt.any():
        return occ
    out = occ.copy()
    out[skirt] = False
    lab, n = ndimage.label(out)
    if n > 1:  # what the trim cut off (a thin part joined only by its skirt) goes too
        out = lab == (np.bincount(lab.ravel())[1:].argmax() + 1)
    return out


def _footprint(pts: np.ndarray, grow: float = 0.0):
    """The convex hull of ``pts``' footprint (plane frame, x and y), grown by ``grow``, as a
    matplotlib path; None when degenerate."""
    from matplotlib.path import Path as MPath
    from scipy.spatial import ConvexHull, QhullError

    xy = np.asarray(pts, float)[:, :2]
    if grow > 0 and len(xy):
        a = np.linspace(0, 2 * np.pi, 16, endpoint=False)
        xy = (xy[:, None, :] + grow * np.stack([np.cos(a), np.sin(a)], 1)[None]).reshape(-1, 2)
    if len(xy) < 3:
        return None
    try:
        return MPath(xy[ConvexHull(xy).vertices])
    except QhullError:
        return None


def _fill_columns(
    centres: np.ndarray,
    shape,
    pts: np.ndarray,
    height: float,
    within: np.ndarray | None = None,
    margin: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Two (shape) bool arrays over the voxel centres (plane frame): those below ``height`` inside
    the footprint of ``pts`` (plane frame; and inside the footprint of ``within``, the support's
    own surface, when given: not under a part of the stander that overhangs the support's edge),
    and those at or above ``height`` inside that footprint grown by ``margin``."""
    foot, grown = _footprint(pts), _footprint(pts, margin)
    own = _footprint(within) if within is not None and len(within) else None
    low = centres[:, 2] < height
    below = np.zeros(len(centres), bool)
    above = np.zeros(len(centres), bool)
    if foot is not None:
        below[low] = foot.contains_points(centres[low, :2])
        if own is not None:
            below[low] &= own.contains_points(centres[low, :2])
    if grown is not None:
        above[~low] = grown.contains_points(centres[~low, :2])
    return below.reshape(shape), above.reshape(shape)


def solid_mesh(occ: np.ndarray, lo: np.ndarray, voxel: float, T: np.ndarray, smooth: int) -> trimesh.Trimesh:
    """The voxel boundary of ``occ`` (plane frame, grid origin ``lo``), Taubin-smoothed with the
    vertices on the table plane pinned, in the table frame."""
    corners, tris = voxel_surface(occ)
    local = lo + corners * voxel
    mesh = trimesh.Trimesh(local @ T[:3, :3].T + T[:3, 3], tris, process=False)
    if smooth > 0 and len(tris):
        smoothed = taubin_smooth(local, tris, pinned=corners[:, 2] == 0, iterations=smooth)
        mesh.vertices = smoothed @ T[:3, :3].T + T[:3, 3]  # the bottom stays on the table
    return mesh


def taubin_smooth(
    vertices: np.ndarray,
    faces: np.ndarray,
    pinned: np.ndarray | None = None,
    iterations: int = 5,
    lamb: float = 0.5,
    mu: float = 0.53,
) -> np.ndarray:
    """Taubin smoothing (a shrink step ``lamb`` then an inflate step ``mu`` per iteration) with the
    umbrella operator over each vertex's *distinct* neighbours; ``pinned`` vertices do not move.

    Not ``trimesh.smoothing.filter_taubin``: its operator counts an edge once per face using it
    but sums each neighbour once, so at the non-manifold corners of a voxel boundary (two voxels
    touching along an edge) its weights sum to 5/6-11/12 instead of 1 and every step pulls such a
    vertex towards the coordinate origin, then pushes it away: a spike of ~1 % of the vertices
    reaching ~9 cm out of a cucumber, which the convex hulls and the mesh's centre of mass followed."""
    import scipy.sparse as sp

    v = np.asarray(vertices, float).copy()
    n = len(v)
    f = np.asarray(faces, np.int64)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    e = e[e[:, 0] != e[:, 1]]
    adj = sp.coo_matrix(
        (np.ones(2 * len(e)), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), (n, n)
    ).tocsr()  # sums an edge's repeats (one per face using it, both directions) into one entry
    adj.data[:] = 1.0  # each distinct neighbour once
    deg = np.asarray(adj.sum(1)).ravel()
    free = (deg > 0) if pinned is None else (deg > 0) & ~np.asarray(pinned, bool)
    inv = np.where(deg > 0, 1.0 / np.maximum(deg, 1), 0.0)[:, None]
    for _ in range(iterations):
        for w in (lamb, -mu):
            delta = adj @ v * inv - v
            v[free] += w * delta[free]
    return v


# ----------------------------------------------------------------------------- collision


@contextlib.contextmanager
def _quiet_stdout():
    """V-HACD prints its progress from C++: silence fd 1 while it runs."""
    try:
        fd = os.dup(1)
    except OSError:
        yield
        return
    with open(os.devnull, "w") as null:
        os.dup2(null.fileno(), 1)
        try:
            yield
        finally:
            os.dup2(fd, 1)
            os.close(fd)


def decompose(mesh_obj: Path, out_obj: Path, cfg: ReconstructConfig) -> tuple[str, int]:
    """Convex decomposition of ``mesh_obj`` into ``out_obj`` (one OBJ object per hull).

    Returns (method, number of hulls)."""
    method = cfg.decomposition
    if method in ("auto", "coacd"):
        try:
            import coacd  # noqa: F401

            method = "coacd"
        except ImportError:
            if method == "coacd":
                raise StageError(
                    STAGE,
                    "twin.decomposition=coacd but coacd is not installed",
                    None,
                    "pip install coacd, or set twin.decomposition=vhacd",
                ) from None
            method = "vhacd"
    mesh = trimesh.load(mesh_obj, force="mesh", process=False)
    if method == "coacd":
        import coacd

        parts = coacd.run_coacd(
            coacd.Mesh(np.asarray(mesh.vertices), np.asarray(mesh.faces)), threshold=cfg.coacd_threshold
        )
        hulls = [trimesh.Trimesh(vs, fs) for vs, fs in parts]
    elif method == "vhacd":
        import pybullet as p

        with tempfile.TemporaryDirectory() as td, _quiet_stdout():
            p.vhacd(
                str(mesh_obj),
                str(out_obj),
                str(Path(td) / "vhacd.log"),
                concavity=cfg.vhacd_concavity,
                resolution=cfg.vhacd_resolution,
            )
        if not out_obj.is_file() or out_obj.stat().st_size == 0:
            hulls = [mesh.convex_hull]
        else:
            if not cfg.fit_hulls:
                return "vhacd", sum(1 for line in out_obj.read_text().splitlines() if line.startswith("o "))
            hulls = fit_hulls(obj_hulls(out_obj), np.asarray(mesh.vertices), cfg.voxel_m)
    else:
        hulls = [mesh.convex_hull]
    write_hulls(out_obj, hulls)
    return method, len(hulls)


HULL_MAX_VERTICES = 64
"""Vertices a fitted hull keeps at most (:func:`fit_hulls`), as many as V-HACD's own."""


def fit_hulls(hulls: list[np.ndarray], vertices: np.ndarray, margin: float) -> list[trimesh.Trimesh]:
    """Each of V-HACD's ``hulls`` (vertex arrays) replaced by the convex hull of the mesh
    ``vertices`` inside it (grown by ``margin``), at most :data:`HULL_MAX_VERTICES` of them, picked
    farthest-first so the hull approaches the mesh from inside. V-HACD hulls its own voxels, so
    they stand proud of the mesh: on clean_up_s0's default twin the sponge's one hull was 1.2 mm
    longer a side than its closed mesh and 1.2 mm wider, and the open fingers (8 cm apart across a
    5.4 cm sponge) closed on a hull 6.5 cm wide. A hull with fewer than four mesh vertices inside,
    or flat, is kept as it is."""
    out = []
    for h in hulls:
        inside = vertices[inside_hulls(vertices, [h], margin)]
        fitted = _farthest_hull(inside, HULL_MAX_VERTICES) if len(inside) >= 4 else None
        out.append(fitted if fitted is not None else trimesh.convex.convex_hull(h))
    return out


def _farthest_hull(points: np.ndarray, max_vertices: int) -> trimesh.Trimesh | None:
    """The convex hull of at most ``max_vertices`` of ``points``: from the hull's vertices, the one
    farthest outside the hull of those picked so far, each in turn; None if ``points`` are flat."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        full = ConvexHull(points)
    except (QhullError, ValueError):
        return None
    cand = points[full.vertices]
    if len(cand) > max_vertices:
        centre = cand.mean(0)
        picked = list(np.argsort(-np.linalg.norm(cand - centre, axis=1))[:1])
        # Seed with a tetrahedron: the farthest from the first, from that line, from that plane.
        d = np.linalg.norm(cand - cand[picked[0]], axis=1)
        picked.append(int(d.argmax()))
        a, b = cand[picked[0]], cand[picked[1]]
        u = (b - a) / max(np.linalg.norm(b - a), 1e-12)
        off = (cand - a) - np.outer((cand - a) @ u, u)
        picked.append(int(np.linalg.norm(off, axis=1).argmax()))
        n = np.cross(b - a, cand[picked[2]] - a)
        picked.append(int(np.abs((cand - a) @ n).argmax()))
        while len(picked) < max_vertices:
            try:
                eq = ConvexHull(cand[picked]).equations
            except (QhullError, ValueError):
                break
            outside = (cand @ eq[:, :3].T + eq[:, 3]).max(1)
            k = int(outside.argmax())
            if outside[k] <= 1e-6:
                break
            picked.append(k)
        cand = cand[sorted(set(picked))]
    try:
        return trimesh.convex.convex_hull(cand)
    except (QhullError, ValueError):
        return None


def write_hulls(path: Path, hulls: list[trimesh.Trimesh]) -> None:
    lines, base = [], 1
    for i, h in enumerate(hulls):
        lines.append(f"o hull_{i}")
        lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in h.vertices]
        lines += [f"f {a + base} {b + base} {c + base}" for a, b, c in h.faces]
        base += len(h.vertices)
    path.write_text("\n".join(lines) + "\n")


def obj_vertices(path: Path) -> np.ndarray:
    rows = [line.split()[1:4] for line in path.read_text().splitlines() if line.startswith("v ")]
    return np.asarray(rows, float).reshape(-1, 3)


def _f(v) -> str:
    return " ".join(f"{float(x):.6g}" for x in v)


def object_urdf(name: str, mass: float, inertia: np.ndarray, rgba, children=(), concave: bool = False) -> str:
    """One base link (visual.obj, collision.obj); ``children`` (from :func:`part_link`) each a link
    on its joint, frames aligned with the base's. ``concave``: the base's collision.obj is one
    concave triangle mesh (a static object), not a set of convex hulls."""
    links, joints = [], []
    for ch in children:
        link, i = ch["link"], ch["inertia"]
        links.append(f"""  <link name="{link}">
    <inertial>
      <origin xyz="{_f(ch["com_in_link"])}" rpy="0 0 0"/>
      <mass value="{ch["mass"]:.6g}"/>
      <inertia ixx="{i[0]:.6g}" ixy="0" ixz="0" iyy="{i[1]:.6g}" iyz="0" izz="{i[2]:.6g}"/>
    </inertial>
    <visual>
      <geometry><mesh filename="{link}_visual.obj" scale="1 1 1"/></geometry>
      <material name="{link}_colour"><color rgba="{_f(ch["rgba"])}"/></material>
    </visual>
    <collision>
      <geometry><mesh filename="{link}_collision.obj" scale="1 1 1"/></geometry>
    </collision>
  </link>
""")
        joints.append(f"""  <joint name="{ch["joint"]}" type="{ch["type"]}">
    <parent link="{name}"/>
    <child link="{link}"/>
    <origin xyz="{_f(ch["xyz"])}" rpy="0 0 0"/>
    <axis xyz="{_f(ch["axis"])}"/>
    <limit lower="{ch["lower"]:.6g}" upper="{ch["upper"]:.6g}" effort="50" velocity="1"/>
  </joint>
""")
    return f"""<?xml version="1.0"?>
<robot name="{name}">
  <link name="{name}">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="{mass:.6g}"/>
      <inertia ixx="{inertia[0]:.6g}" ixy="0" ixz="0" iyy="{inertia[1]:.6g}" iyz="0" izz="{inertia[2]:.6g}"/>
    </inertial>
    <visual>
      <geometry><mesh filename="visual.obj" scale="1 1 1"/></geometry>
      <material name="{name}_colour"><color rgba="{_f(rgba)}"/></material>
    </visual>
    <collision{' concave="yes"' if concave else ""}>
      <geometry><mesh filename="collision.obj" scale="1 1 1"/></geometry>
    </collision>
  </link>
{"".join(links)}{"".join(joints)}</robot>
"""


def voxel_inertia(solid: Solid, com: np.ndarray, mass: float) -> np.ndarray:
    """Principal-axis-free diagonal inertia (table-frame axes) of a voxel solid about ``com``."""
    cells = solid.centres_world() - com
    return (
        mass
        * np.array(
            [
                (cells[:, 1] ** 2 + cells[:, 2] ** 2).mean(),
                (cells[:, 0] ** 2 + cells[:, 2] ** 2).mean(),
                (cells[:, 0] ** 2 + cells[:, 1] ** 2).mean(),
            ]
        )
        + mass * solid.voxel**2 / 6
    )


def split_parts(solid: Solid, parts, plane: Plane, name: str, smooth: int = 5) -> tuple[Solid, list]:
    """Cut each user-declared part (:class:`PartRegion` or :class:`JointRegion`) out of ``solid``.

    A part is the solid's voxels over its footprint (the rectangle ``size`` around ``point``, along
    ``yaw_deg`` or the solid's long axis) within ``thickness`` of the footprint's top surface (the
    median top of its voxel columns). The body loses those voxels, plus a one-voxel margin around
    the footprint and, under a prismatic part, the depth the part travels along the table normal
    (so the part can move). Returns (the body's solid, [(part or joint name, region, part solid)])."""
    occ = solid.occupancy.copy()
    v, lo, T = solid.voxel, solid.origin, solid.to_world
    Rinv = T[:3, :3].T
    nx, ny, nz = occ.shape
    X, Y = np.meshgrid(lo[0] + (np.arange(nx) + 0.5) * v, lo[1] + (np.arange(ny) + 0.5) * v, indexing="ij")
    zc = lo[2] + (np.arange(nz) + 0.5) * v
    cols = occ.any(2)
    xy = np.stack([X[cols], Y[cols]], 1)
    out = []
    for jname, jr in parts:
        what, key = ("joint", "joints") if isinstance(jr, JointRegion) else ("part", "parts")
        click = Rinv @ (np.asarray(jr.point, float) - T[:3, 3])
        if jr.yaw_deg is None:
            ev, evec = np.linalg.eigh(np.cov((xy - xy.mean(0)).T))
            u = evec[:, -1]
        else:
            y = math.radians(jr.yaw_deg)
            u = (Rinv @ np.array([math.cos(y), math.sin(y), 0.0]))[:2]
        u = u / np.linalg.norm(u)
        w = np.array([-u[1], u[0]])
        s = (X - click[0]) * u[0] + (Y - click[1]) * u[1]
        t = (X - click[0]) * w[0] + (Y - click[1]) * w[1]
        half = np.asarray(jr.size, float) / 2
        foot = (np.abs(s) <= half[0]) & (np.abs(t) <= half[1])
        col = occ & foot[:, :, None]
        has = col.any(2)
        if not has.any():
            raise StageError(
                STAGE,
                f"{what} '{jname}': no part of '{name}' under its footprint around {list(jr.point)}",
                None,
                f"check twin.build.{key}: point (table frame) and size must cover the part",
            )
        top_idx = nz - 1 - np.argmax(col[:, :, ::-1], axis=2)
        top = float(np.median(lo[2] + (top_idx[has] + 1) * v))
        part = col & (zc > top - jr.thickness)[None, None, :]
        travel = 0.0  # a static part or a revolute one: nothing below it moves out of its way
        if isinstance(jr, JointRegion) and jr.type == "prismatic":
            axis = np.asarray(jr.axis, float) / np.linalg.norm(jr.axis)
            travel = max(abs(jr.lower), abs(jr.upper)) * abs(float(axis @ plane.normal))
        grown = (np.abs(s) <= half[0] + v) & (np.abs(t) <= half[1] + v)
        cut = occ & grown[:, :, None] & (zc > top - jr.thickness - travel)[None, None, :]
        if not part.any() or cut.sum() >= occ.sum():
            raise StageError(
                STAGE,
                f"{what} '{jname}': it would take all of '{name}' (or nothing)",
                None,
                f"check twin.build.{key}: size and thickness",
            )
        occ &= ~cut
        out.append((jname, jr, Solid(part, lo, v, T, solid_mesh(part, lo, v, T, 0))))
    body = Solid(occ, lo, v, T, solid_mesh(occ, lo, v, T, smooth))
    return body, out


def part_link(jname: str, jr: JointRegion, part: Solid, base_com, density, d: Path, rgba, min_mass) -> dict:
    """Write a part's visual and collision (one convex hull) into ``d``; its URDF link and joint."""
    pcom = part.centroid
    origin = np.asarray(jr.origin, float) if (jr.type == "revolute" and len(jr.origin) == 3) else pcom
    mesh = part.mesh.copy()
    mesh.apply_translation(-origin)
    mesh.export(d / f"{jr.link}_visual.obj")
    write_hulls(d / f"{jr.link}_collision.obj", [mesh.convex_hull])
    mass = max(min_mass, part.volume * density)
    return {
        "joint": jname,
        "link": jr.link,
        "type": jr.type,
        "xyz": origin - base_com,
        "axis": np.asarray(jr.axis, float) / np.linalg.norm(jr.axis),
        "lower": jr.lower,
        "upper": jr.upper,
        "mass": mass,
        "volume": part.volume,
        "inertia": voxel_inertia(part, pcom, mass),
        "com_in_link": pcom - origin,
        "rgba": rgba,
    }


def background_urdf(box_center, box_half, rpy, has_mesh: bool, rgba) -> str:
    mesh = (
        '\n    <collision concave="yes">\n      <geometry><mesh filename="collision.obj" scale="1 1 1"/></geometry>\n'
        "    </collision>"
        if has_mesh
        else ""
    )
    return f"""<?xml version="1.0"?>
<robot name="background">
  <link name="background" concave="yes">
    <inertial>
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <geometry><mesh filename="visual.obj" scale="1 1 1"/></geometry>
      <material name="background_colour"><color rgba="{_f(rgba)}"/></material>
    </visual>
    <collision>
      <origin xyz="{_f(box_center)}" rpy="{_f(rpy)}"/>
      <geometry><box size="{_f(2 * np.asarray(box_half))}"/></geometry>
    </collision>{mesh}
  </link>
</robot>
"""


def _rgba(mesh: trimesh.Trimesh) -> list[float]:
    c = getattr(mesh.visual, "vertex_colors", None)
    if c is None or len(c) == 0:
        return [0.7, 0.7, 0.7, 1.0]
    rgb = np.median(np.asarray(c)[:, :3], 0) / 255.0
    return [*rgb.tolist(), 1.0]


def _rpy_from_z(n: np.ndarray) -> list[float]:
    """Roll/pitch turning +z onto ``n`` (yaw 0)."""
    n = n / np.linalg.norm(n)
    pitch = math.atan2(n[0], n[2])
    roll = -math.asin(np.clip(n[1], -1, 1))
    return [roll, pitch, 0.0]


# ----------------------------------------------------------------------------- Gaussians


def _distance(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    from pwtf.mesh.metrics import point_to_surface

    if len(mesh.faces) == 0 or len(points) == 0:
        return np.full(len(points), np.inf)
    return point_to_surface(points, mesh)


def anchor_gaussians(
    means: np.ndarray, object_meshes: list[trimesh.Trimesh], background: trimesh.Trimesh, radius: float
) -> np.ndarray:
    """(N,) 0 = background, k = object k (1-based), per the nearest-surface rule (module doc)."""
    if not object_meshes or len(means) == 0:
        return np.zeros(len(means), np.int64)
    d = np.stack([_distance(m, means) for m in object_meshes])
    d_bg = _distance(background, means)
    k = d.argmin(0)
    best = d[k, np.arange(len(means))]
    return np.where((best < radius) & (best <= d_bg), k + 1, 0).astype(np.int64)


def split_part_gaussians(means: np.ndarray, b: BuiltObject) -> np.ndarray:
    """(N,) -1 = the base link, i = part i of ``b.parts``: the nearest of the base's and the parts'
    closed meshes (table frame) for each of an object's Gaussian ``means``."""
    meshes = [b.base_mesh, *(m for _, m, _ in b.parts)]
    d = np.stack([_distance(m, means) for m in meshes]) if len(means) else np.zeros((len(meshes), 0))
    return d.argmin(0) - 1


def robot_crop_mask(points: np.ndarray, plane: Plane, mount, cfg: TwinBuildConfig) -> np.ndarray:
    """(N,) True for ``points`` (table frame) inside the robot's crop cylinder (see
    :attr:`TwinBuildConfig.robot_crop`) around the ``mount`` position."""
    pts = np.asarray(points, float).reshape(-1, 3)
    if not cfg.robot_crop or len(pts) == 0:
        return np.zeros(len(pts), bool)
    h = plane.height(pts)
    rel = plane.project(pts) - plane.project(np.asarray(mount, float)[None])[0]
    r = np.linalg.norm(rel, axis=1)
    return (
        (r < cfg.robot_crop_radius_m) & (h > cfg.robot_crop_min_height_m) & (h < cfg.robot_crop_max_height_m)
    )


def crop_robot(
    bg: trimesh.Trimesh, plane: Plane, mount, cfg: TwinBuildConfig
) -> tuple[trimesh.Trimesh, dict]:
    """The background mesh without its faces that touch the robot's crop cylinder, and counts."""
    inside = robot_crop_mask(bg.vertices, plane, mount, cfg)
    stats = {
        "enabled": bool(cfg.robot_crop),
        "mount": [float(x) for x in mount],
        "radius_m": cfg.robot_crop_radius_m,
        "height_m": [cfg.robot_crop_min_height_m, cfg.robot_crop_max_height_m],
        "vertices_removed": int(inside.sum()),
        "faces_removed": 0,
    }
    if not inside.any():
        return bg, stats
    drop = inside[bg.faces].any(1)
    stats["faces_removed"] = int(drop.sum())
    out = bg.submesh([np.nonzero(~drop)[0]], append=True) if (~drop).any() else trimesh.Trimesh()
    return out, stats


def obj_hulls(path: Path) -> list[np.ndarray]:
    """The vertices of each object (``o`` group: one convex hull) of a collision OBJ."""
    hulls: list[list] = [[]]
    for line in Path(path).read_text().splitlines():
        if line.startswith("o ") and hulls[-1]:
            hulls.append([])
        elif line.startswith("v "):
            hulls[-1].append(line.split()[1:4])
    return [np.asarray(h, float) for h in hulls if len(h) >= 4]


def inside_hulls(points: np.ndarray, hulls: list[np.ndarray], margin: float = 0.0) -> np.ndarray:
    """(N,) bool: ``points`` inside any of the convex ``hulls`` (vertex arrays) grown by ``margin``."""
    from scipy.spatial import ConvexHull, QhullError

    out = np.zeros(len(points), bool)
    for h in hulls:
        try:
            eq = ConvexHull(h).equations  # n . x + d <= 0 inside, n unit length
        except (QhullError, ValueError):
            continue
        lo, hi = h.min(0) - margin, h.max(0) + margin
        cand = np.nonzero(~out & np.all((points >= lo) & (points <= hi), 1))[0]
        if len(cand):
            out[cand] = (points[cand] @ eq[:, :3].T + eq[:, 3]).max(1) <= margin
    return out


def decimate(mesh: trimesh.Trimesh, max_faces: int) -> trimesh.Trimesh:
    """``mesh`` with at most ``max_faces`` faces (quadric decimation; ``mesh`` itself when it has
    no more, or ``max_faces`` is 0)."""
    if max_faces <= 0 or len(mesh.faces) <= max_faces:
        return mesh
    import open3d as o3d

    om = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(np.asarray(mesh.vertices, float)),
        o3d.utility.Vector3iVector(np.asarray(mesh.faces, np.int32)),
    )
    small = om.simplify_quadric_decimation(target_number_of_triangles=int(max_faces))
    return trimesh.Trimesh(np.asarray(small.vertices), np.asarray(small.triangles), process=True)


def background_collision(
    bg: trimesh.Trimesh,
    plane: Plane,
    object_meshes: list[trimesh.Trimesh],
    cfg: ReconstructConfig,
    hulls: list[np.ndarray] = (),
) -> trimesh.Trimesh | None:
    """The background's parts above the table (static clutter) as one concave collision mesh, or
    None. Faces within ``object_clearance`` of an object or of one of the movable objects'
    convex ``hulls`` (table frame; they span what the closed mesh leaves open, a basket's
    interior), and connected parts smaller than ``segment.min_candidate_faces`` are left out:
    TSDF crumbs at an object's rim, or the floor of a basket its segmentation missed, would
    otherwise sit inside its hulls and kick it at load (cucumber_basket_s0, default profile: the
    basket's unsegmented floor, 2925 faces 2-10 mm high and 1-7 cm from its walls, threw it 258 mm)."""
    if len(bg.faces) == 0:
        return None
    keep = plane.height(bg.triangles_center) > cfg.segment.min_height
    for m in object_meshes:
        if keep.any():
            idx = np.nonzero(keep)[0]
            keep[idx[_distance(m, bg.triangles_center[idx]) < cfg.object_clearance]] = False
    if len(hulls) and keep.any():
        idx = np.nonzero(keep)[0]
        keep[idx[inside_hulls(bg.triangles_center[idx], list(hulls), cfg.object_clearance)]] = False
    if keep.sum() < cfg.segment.min_candidate_faces:
        return None
    part = bg.submesh([np.nonzero(keep)[0]], append=True)
    labels = trimesh.graph.connected_component_labels(part.face_adjacency, node_count=len(part.faces))
    sizes = np.bincount(labels)
    big = sizes[labels] >= cfg.segment.min_candidate_faces
    if big.sum() == 0:
        return None
    return part.submesh([np.nonzero(big)[0]], append=True)


# ----------------------------------------------------------------------------- the twin


@dataclass
class BuiltObject:
    name: str
    role: str
    solid: Solid | None
    """None for a flat object (a spill): it has a surface, no volume."""
    com: np.ndarray
    mass: float
    hulls: int
    method: str
    pose: Pose
    surface: trimesh.Trimesh | None = None
    """The mesh Gaussians are anchored to (the closed mesh, or the flat patch), table frame."""
    joints: list = field(default_factory=list)
    """schemas.Joint of the user-declared moving parts (:class:`JointRegion`)."""
    links: dict = field(default_factory=dict)
    parts: list = field(default_factory=list)
    """Jointed parts: [(link name, its closed mesh (table frame), its link frame's origin (table
    frame, axes aligned with the table's))]."""
    base_mesh: trimesh.Trimesh | None = None
    """With ``parts``: the base link's closed mesh (the body without its parts), table frame."""
    segmented: trimesh.Trimesh | None = None
    """This body's part of the segmented surface (None: the whole segmented object's)."""
    part_of: str = ""
    """A named static part (:class:`PartRegion`): the object it was cut out of."""

    @property
    def flat(self) -> bool:
        return self.solid is None

    def movable_body(self, cfg: TwinBuildConfig) -> bool:
        """Whether it is a rigid body that moves in the twin (not flat, not ``static``, not a
        named static part)."""
        return not self.flat and self.name not in cfg.static and not self.part_of


def _robot(robot: RobotSpec | None, cfg: ReconstructConfig) -> RobotSpec:
    if robot is not None:
        return robot
    yaw = math.radians(cfg.robot_yaw_deg)
    return RobotSpec(
        base_pose=Pose(list(cfg.robot_position), [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])
    )


def flat_urdf(name: str, rgba) -> str:
    return f"""<?xml version="1.0"?>
<robot name="{name}">
  <link name="{name}">
    <inertial>
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <geometry><mesh filename="visual.obj" scale="1 1 1"/></geometry>
      <material name="{name}_colour"><color rgba="{_f(rgba)}"/></material>
    </visual>
  </link>
</robot>
"""


def support_height(seg, k: int, cfg: ReconstructConfig) -> float:
    """The floor of object ``k``'s solid (see :func:`support_of`)."""
    return support_of(seg, k, cfg)[0]


def support_of(seg, k: int, cfg: ReconstructConfig) -> tuple[float, int]:
    """How high over the table plane object ``k`` stands (0: on the table). Where the object's
    seen surface stops above ``support_min_height`` (its lowest 1 %), the upward-facing scene faces
    that are not its own within ``support_ring`` of its footprint and within ``support_tolerance``
    of that level are what it stands on (a charger plugged into its power strip: the strip's top,
    never seen under it); their median height, down to a multiple of ``voxel_m``, is the floor of
    its solid. Returns (floor, the label
    most of those faces carry: 0 the background, j + 1 object j); (0.0, 0) on the table."""
    from scipy.spatial import cKDTree

    mesh = seg.mesh
    own = seg.face_labels == k + 1
    if mesh is None or not own.any() or cfg.support_ring <= 0:
        return 0.0, 0
    centres = np.asarray(mesh.triangles_center)
    h = seg.plane.height(centres)
    bottom = float(np.percentile(h[own], 1))
    if bottom <= cfg.support_min_height:
        return 0.0, 0
    e1, e2 = seg.plane.basis()
    xy = np.stack([centres @ e1, centres @ e2], 1)
    up = np.asarray(mesh.face_normals) @ seg.plane.normal > 0.8
    lo, hi = xy[own].min(0) - cfg.support_ring, xy[own].max(0) + cfg.support_ring
    level = (h > bottom - cfg.support_tolerance) & (h < bottom + 0.5 * cfg.support_tolerance)
    ring = np.nonzero(~own & up & level & np.all((xy >= lo) & (xy <= hi), 1))[0]
    if len(ring) < 10:
        return 0.0, 0
    d, _ = cKDTree(xy[own]).query(xy[ring], distance_upper_bound=cfg.support_ring)
    ring = ring[np.isfinite(d)]
    if len(ring) < 10:
        return 0.0, 0
    floor = float(np.median(h[ring]))
    if floor <= cfg.support_min_height:
        return 0.0, 0
    # Down to a level of the voxel grid (the solids' grids start at the table plane): the
    # stander's solid then starts exactly where the support's filled seat ends, not inside it.
    floor = math.floor(floor / cfg.voxel_m + 1e-6) * cfg.voxel_m
    return floor, int(np.bincount(seg.face_labels[ring]).argmax())


def stand_lift(hv: np.ndarray, support: trimesh.Trimesh, plane: Plane, cfg: TwinBuildConfig) -> float:
    """How far to raise an object whose collision vertices are ``hv`` (table frame) so that each
    lies ``clearance_m`` above the top of the ``support``'s collision mesh straight below it
    (rays cast down from ``support_tolerance`` above each vertex: a support reaching higher than
    that over a vertex is not what it stands on there). 0 when nothing of the support is below."""
    import open3d as o3d
    import open3d.core as o3c

    if len(hv) == 0 or len(support.faces) == 0:
        return 0.0
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3c.Tensor(np.asarray(support.vertices, np.float32)), o3c.Tensor(np.asarray(support.faces, np.uint32))
    )
    start = np.asarray(hv, float) + cfg.support_tolerance * plane.normal
    rays = np.concatenate([start, np.broadcast_to(-plane.normal, start.shape)], 1).astype(np.float32)
    t = scene.cast_rays(o3c.Tensor(rays))["t_hit"].numpy()
    hit = np.isfinite(t)
    if not hit.any():
        return 0.0
    need = cfg.clearance_m + cfg.support_tolerance - t[hit]  # support top over each vertex + clearance
    return float(max(0.0, need.max()))


def _flat_object(c, surface: trimesh.Trimesh, plane: Plane, out_dir: Path, cfg: ReconstructConfig):
    """A flat thing on the table (a spill): a static, visual-only patch and a goal region."""
    from pwtf.schemas import Region

    lifted = surface.copy()
    lifted.vertices = plane.project(lifted.vertices) + cfg.flat_lift_m * plane.normal
    w = lifted.area_faces[:, None]
    com = (lifted.triangles_center * w).sum(0) / max(float(w.sum()), 1e-12)
    d = out_dir / "objects" / slug(c.name)
    d.mkdir(parents=True)
    local = lifted.copy()
    local.apply_translation(-com)
    local.export(d / "visual.obj")
    surface.export(d / "surface.ply")
    (d / f"{slug(c.name)}.urdf").write_text(flat_urdf(slug(c.name), _rgba(surface)))
    lo, hi = lifted.bounds
    region = Region(c.name, ((lo + hi) / 2).tolist(), np.maximum((hi - lo) / 2, 0.0005).tolist())
    b = BuiltObject(c.name, c.role, None, com, 0.0, 0, "flat", Pose([float(x) for x in com]), lifted)
    return b, region


def surface_faces_in(surface: trimesh.Trimesh, part: Solid, margin_voxels: int = 2) -> np.ndarray:
    """(F,) bool: the faces of ``surface`` whose centres lie in ``part``'s voxels grown by
    ``margin_voxels`` (the seen surface of a part cut out of its object's solid)."""
    occ = (
        ndimage.binary_dilation(part.occupancy, iterations=margin_voxels) if margin_voxels else part.occupancy
    )
    T = part.to_world
    local = (np.asarray(surface.triangles_center) - T[:3, 3]) @ T[:3, :3]
    idx = np.floor((local - part.origin) / part.voxel).astype(np.int64)
    inside = np.all((idx >= 0) & (idx < np.asarray(occ.shape)), axis=1)
    out = np.zeros(len(idx), bool)
    out[inside] = occ[tuple(idx[inside].T)]
    return out


def static_part_body(
    name: str, parent, part: Solid, surface: trimesh.Trimesh, density: float, out_dir: Path, cfg
) -> tuple[BuiltObject, dict]:
    """Write a named static part (:class:`PartRegion`, cut out of ``parent``'s solid) as its own
    static body under ``out_dir/objects/<name>/``: closed mesh, one convex hull, its part of the
    segmented ``surface`` and a URDF; return it and its metrics.json entry."""
    com = part.centroid
    d = out_dir / "objects" / slug(name)
    d.mkdir(parents=True)
    local = part.mesh.copy()
    local.apply_translation(-com)
    local.export(d / "visual.obj")
    write_hulls(d / "collision.obj", [local.convex_hull])
    faces = np.nonzero(surface_faces_in(surface, part))[0]
    own = surface.submesh([faces], append=True) if len(faces) else part.mesh
    own.export(d / "surface.ply")
    mass = max(cfg.min_mass, part.volume * density)
    (d / f"{slug(name)}.urdf").write_text(
        object_urdf(slug(name), mass, voxel_inertia(part, com, mass), _rgba(own))
    )
    b = BuiltObject(name, "part", part, com, mass, 1, "hull", Pose([float(x) for x in com]), part.mesh)
    b.segmented, b.part_of = own, parent.name
    stats = {
        "com": com.tolist(),
        "volume_m3": part.volume,
        "mass_kg": mass,
        "density_kg_m3": density,
        "hulls": 1,
        "decomposition": "hull",
        "lift_m": 0.0,
        "part_of": parent.name,
        "surface_faces": int(len(faces)),
    }
    return b, stats


def attach_plugs(objects: list[TwinObject], plugs: dict[str, PlugSpec]) -> None:
    """Give each plugged object a break-away joint ``plug`` to what it is plugged into, connected
    at the poses the twin has them in (the child's URDF frame in the parent's)."""
    import pybullet as p

    by_name = {o.name: o for o in objects}
    for name, plug in plugs.items():
        for needed in (name, plug.into):
            if needed not in by_name:
                raise StageError(
                    STAGE,
                    f"twin.build.plugs.{name}: no object '{needed}' in the twin (objects: {sorted(by_name)})",
                    fix="name the segmented objects (segment.movable / segment.targets) in conf/objects/<scene>.yaml",
                )
        child, parent = by_name[name], by_name[plug.into]
        if not child.movable:
            raise StageError(
                STAGE,
                f"twin.build.plugs.{name}: '{name}' is not movable in the twin",
                fix="a plugged object must be movable: remove it from twin.build.static",
            )
        inv_pos, inv_quat = p.invertTransform(parent.pose.position, parent.pose.quaternion)
        pos, quat = p.multiplyTransforms(inv_pos, inv_quat, child.pose.position, child.pose.quaternion)
        axis = []
        if plug.axis:
            R = np.array(p.getMatrixFromQuaternion(parent.pose.quaternion)).reshape(3, 3)
            a = R.T @ np.asarray(plug.axis, float)
            axis = (a / np.linalg.norm(a)).tolist()
        child.breakable_joints.append(
            schemas.BreakableJoint(
                name="plug",
                parent=plug.into,
                pose=Pose(list(pos), list(quat)),
                break_force=float(plug.break_force),
                axis=axis,
                # The socket's recess was never seen: plug and socket are fused solids here.
                collide_connected=False,
            )
        )


def build_twin(
    seg: Segmentation,
    gaussians,
    out_dir: Path,
    scene: str,
    cfg: ReconstructConfig,
    robot: RobotSpec | None = None,
) -> tuple[Twin, list[BuiltObject], dict]:
    """Write the twin's files into ``out_dir`` (an empty, temporary folder) and return the manifest."""
    from pwtf.splat.ply import write_ply

    stats: dict = {"objects": {}}
    built: list[BuiltObject] = []
    object_meshes = []
    (out_dir / "objects").mkdir(parents=True, exist_ok=True)
    regions = []
    supports = [
        support_of(seg, k, cfg) if cfg.stand_on_support and c.kind != "color" else (0.0, 0)
        for k, c in enumerate(seg.objects)
    ]
    solids = {c.name for c in seg.objects if c.kind != "color"}
    for key, regions_of in (("parts", cfg.parts), ("joints", cfg.joints)):
        unknown = {n: r.object for n, r in regions_of.items() if r.object not in solids}
        if unknown:
            raise StageError(
                STAGE,
                f"twin.build.{key} {sorted(unknown)} belong to {sorted(set(unknown.values()))}, which "
                f"the segmentation has no solid object of (objects: {sorted(solids)})",
                None,
                f"name an object of segment.movable / segment.targets in twin.build.{key}.<name>.object",
            )
    touching = set()
    if cfg.skirt_height_m > 0:
        solids = [
            seg.object_mesh(k) if c.kind != "color" else trimesh.Trimesh() for k, c in enumerate(seg.objects)
        ]
        touching = touching_objects(solids, cfg.voxel_m)
    for k, c in enumerate(seg.objects):
        t0 = time.perf_counter()
        surface = seg.object_mesh(k)
        if c.kind == "color":
            b, region = _flat_object(c, surface, seg.plane, out_dir, cfg)
            b.segmented = surface
            built.append(b)
            regions.append(region)
            object_meshes.append(b.surface)
            stats["objects"][c.name] = {
                "flat": True,
                "com": b.com.tolist(),
                "area_m2": float(surface.area),
                "time_s": time.perf_counter() - t0,
            }
            continue
        # Objects standing on this one hid its top under them: solid up to where they stand.
        fill = [
            (seg.object_mesh(j).vertices, f) for j, (f, lab) in enumerate(supports) if lab == k + 1 and f > 0
        ]
        solid = solid_from_surface(
            surface,
            seg.plane,
            cfg.voxel_m,
            cfg.smooth_iterations,
            supports[k][0],
            fill,
            cfg.seat_margin,
            (0.0, 0.0) if k in touching else (cfg.skirt_height_m, cfg.skirt_reach_m),
        )
        if solid.volume <= 0 or len(solid.mesh.faces) == 0:
            raise StageError(
                STAGE,
                f"object '{c.name}': its mesh encloses no volume",
                None,
                "check the segmentation picture; the object may be flat or barely seen",
            )
        density, density_source = cfg.density_of(c.name)
        # Named static parts (a xylophone's bars) first: their own bodies, after this one.
        statics = [(n, pr) for n, pr in cfg.parts.items() if pr.object == c.name]
        static_parts, own_surface = [], surface
        if statics:
            solid, static_parts = split_parts(solid, statics, seg.plane, c.name, cfg.smooth_iterations)
            faces = [surface_faces_in(surface, part) for _, _, part in static_parts]
            rest = ~np.any(faces, axis=0)
            own_surface = surface.submesh([np.nonzero(rest)[0]], append=True) if rest.any() else surface
        parts = [(n, jr) for n, jr in cfg.joints.items() if jr.object == c.name]
        body, split = solid, []
        if parts:
            body, split = split_parts(solid, parts, seg.plane, c.name, cfg.smooth_iterations)
        com = body.centroid
        d = out_dir / "objects" / slug(c.name)
        d.mkdir(parents=True)
        local = body.mesh.copy()
        local.apply_translation(-com)
        local.export(d / "visual.obj")
        own_surface.export(d / "surface.ply")
        if c.name in cfg.static and cfg.static_collision == "mesh":
            decimate(local, cfg.static_collision_faces).export(d / "collision.obj")
            method, hulls = "mesh", 0
        else:
            method, hulls = decompose(d / "visual.obj", d / "collision.obj", cfg)
        mass = estimated_mass(
            c.name,
            body.volume,
            body.mesh.convex_hull.volume,
            cfg.density,
            cfg.materials,
            cfg.densities,
            cfg.min_mass,
        )
        inertia = voxel_inertia(body, com, mass)
        children, joints, links, hv_parts, part_frames = [], [], {}, [], []
        for jname, jr, part in split:
            child = part_link(jname, jr, part, com, density, d, _rgba(surface), cfg.min_mass)
            children.append(child)
            part_frames.append((jr.link, part.mesh, com + child["xyz"]))
            hv_parts.append(obj_vertices(d / f"{jr.link}_collision.obj") + com + child["xyz"])
            joints.append(
                schemas.Joint(
                    name=jname,
                    type=jr.type,
                    axis=[float(x) for x in child["axis"]],
                    lower=float(jr.lower),
                    upper=float(jr.upper),
                    stiffness=float(jr.stiffness),
                    damping=float(jr.damping),
                    rest=float(jr.rest),
                    link=jr.link,
                )
            )
            links[jr.link] = jr.link
        (d / f"{slug(c.name)}.urdf").write_text(
            object_urdf(slug(c.name), mass, inertia, _rgba(surface), children, concave=method == "mesh")
        )
        hv = np.concatenate([obj_vertices(d / "collision.obj") + com, *hv_parts])
        lift = max(0.0, cfg.clearance_m - float(seg.plane.height(hv).min())) if len(hv) else cfg.clearance_m
        if c.name in cfg.static:
            lift = 0.0  # never settles: stays where it was seen (its Gaussians with it)
        pose = Pose([float(x) for x in com + lift * seg.plane.normal], [0.0, 0.0, 0.0, 1.0])
        b = BuiltObject(c.name, c.role, solid, com, mass, hulls, method, pose, solid.mesh, joints, links)
        b.parts, b.base_mesh = part_frames, (body.mesh if split else None)
        b.segmented = own_surface
        built.append(b)
        object_meshes.append(solid.mesh)
        stats["objects"][c.name] = {
            "com": com.tolist(),
            "volume_m3": solid.volume,
            "mass_kg": mass,
            "density_kg_m3": density,
            "density_from": density_source,
            "hulls": hulls,
            "decomposition": method,
            "lift_m": lift,
            "time_s": time.perf_counter() - t0,
        }
        if children:
            stats["objects"][c.name]["parts"] = {
                ch["joint"]: {
                    "link": ch["link"],
                    "volume_m3": ch["volume"],
                    "mass_kg": ch["mass"],
                    "origin": (com + ch["xyz"]).tolist(),
                }
                for ch in children
            }
        if static_parts:
            stats["objects"][c.name]["static_parts"] = [n for n, _, _ in static_parts]
        for pname, _, part in static_parts:
            t1 = time.perf_counter()
            pb, st = static_part_body(pname, c, part, surface, density, out_dir, cfg)
            st.update(density_from=density_source, time_s=time.perf_counter() - t1)
            built.append(pb)
            object_meshes.append(part.mesh)
            stats["objects"][pname] = st
    # An object standing on another starts just clear of the support's collision shape, not of
    # the table plane (which its hulls are far above).
    by_name = {b.name: b for b in built}
    for k, (floor, lab) in enumerate(supports):
        if floor <= 0 or not 0 < lab <= len(seg.objects) or seg.objects[k].name in cfg.static:
            continue
        b, under = by_name[seg.objects[k].name], by_name[seg.objects[lab - 1].name]
        if b.flat or under.flat:
            continue
        support = trimesh.load(
            out_dir / "objects" / slug(under.name) / "collision.obj", force="mesh", process=False
        )
        support.apply_translation(under.com)
        hv = obj_vertices(out_dir / "objects" / slug(b.name) / "collision.obj") + b.com
        lift = max(float(stats["objects"][b.name]["lift_m"]), stand_lift(hv, support, seg.plane, cfg))
        b.pose = Pose([float(x) for x in b.com + lift * seg.plane.normal], [0.0, 0.0, 0.0, 1.0])
        stats["objects"][b.name].update(lift_m=lift, stands_on=under.name)
    # Background: patched mesh as visual; a table box plus the parts above the table as collision.
    robot = _robot(robot, cfg)
    mount = np.asarray(robot.base_pose.position, float)
    bg, stats["robot_crop"] = crop_robot(seg.background_mesh(cfg.segment), seg.plane, mount, cfg)
    bdir = out_dir / "background"
    bdir.mkdir()
    bg.export(bdir / "visual.obj")
    bg.export(bdir / "background.ply")
    hulls = []  # the movable objects' hulls where they start
    for b in built:
        if b.movable_body(cfg):
            hulls += [
                h + b.pose.position for h in obj_hulls(out_dir / "objects" / slug(b.name) / "collision.obj")
            ]
    collision = background_collision(bg, seg.plane, object_meshes, cfg, hulls)
    has_mesh = collision is not None
    if has_mesh:
        collision.export(bdir / "collision.obj")
        stats["background_collision_faces"] = len(collision.faces)
    e1, e2 = seg.plane.basis()
    T = plane_frame(seg.plane)
    pv = (np.asarray(seg.mesh.vertices) - T[:3, 3]) @ T[:3, :3]
    lo, hi = pv[:, :2].min(0) - cfg.table_margin, pv[:, :2].max(0) + cfg.table_margin
    centre_p = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, -cfg.table_thickness / 2])
    centre_w = T[:3, :3] @ centre_p + T[:3, 3]
    half = [(hi[0] - lo[0]) / 2, (hi[1] - lo[1]) / 2, cfg.table_thickness / 2]
    (bdir / "background.urdf").write_text(
        background_urdf(centre_w, half, _rpy_from_z(seg.plane.normal), has_mesh, _rgba(bg))
    )
    # Gaussians.
    bg_gauss = ""
    gaussian_paths, link_gaussian_paths = {}, {}
    if gaussians is not None:
        import torch

        means = gaussians.means.detach().cpu().numpy().astype(np.float64)
        owner = anchor_gaussians(means, object_meshes, bg, cfg.gaussian_radius)
        for k, b in enumerate(built):
            idx = np.nonzero(owner == k + 1)[0]
            # A jointed part's Gaussians (nearest its own closed mesh, not the base's) go with its
            # link, stored in the link's frame, so they follow the joint.
            link_of = split_part_gaussians(means[idx], b) if b.parts else np.full(len(idx), -1)
            for i, (link, _, origin) in [(-1, (None, None, b.com)), *enumerate(b.parts)]:
                sel = torch.as_tensor(idx[link_of == i])
                g = gaussians.select(sel)
                g = g.replace(
                    means=g.means - torch.as_tensor(origin, dtype=g.means.dtype),
                    object_id=torch.full((len(sel),), k + 1, dtype=torch.int64),
                )
                rel = f"objects/{slug(b.name)}/" + ("gaussians.ply" if i < 0 else f"{link}_gaussians.ply")
                write_ply(out_dir / rel, g)
                if i < 0:
                    gaussian_paths[b.name] = rel
                    stats["objects"][b.name]["gaussians"] = int(len(sel))
                else:
                    link_gaussian_paths.setdefault(b.name, {})[link] = rel
                    jname = next(j.name for j in b.joints if j.link == link)
                    stats["objects"][b.name]["parts"][jname]["gaussians"] = int(len(sel))
        cropped = (owner == 0) & robot_crop_mask(means, seg.plane, mount, cfg)
        stats["robot_crop"]["gaussians_removed"] = int(cropped.sum())
        sel = torch.as_tensor(np.nonzero((owner == 0) & ~cropped)[0])
        g = gaussians.select(sel)
        write_ply(
            out_dir / "background" / "gaussians.ply",
            g.replace(object_id=torch.zeros(len(sel), dtype=torch.int64)),
        )
        bg_gauss = "background/gaussians.ply"
        stats["background_gaussians"] = int(len(sel))
    objects = [
        TwinObject(
            name=b.name,
            role=b.role,
            urdf=f"objects/{slug(b.name)}/{slug(b.name)}.urdf",
            pose=b.pose,
            movable=not b.flat and b.name not in cfg.static and not b.part_of,
            mass=b.mass if b.name not in cfg.static and not b.part_of else 0.0,
            lateral_friction=cfg.friction,
            gaussians=gaussian_paths.get(b.name, ""),
            joints=list(b.joints),
            links=dict(b.links),
            link_gaussians=link_gaussian_paths.get(b.name, {}),
        )
        for b in built
    ]
    attach_plugs(objects, cfg.plugs)
    twin = Twin(
        scene=scene,
        source="reconstruction",
        robot=robot,
        objects=objects,
        background_urdf="background/background.urdf",
        background_gaussians=bg_gauss,
        regions=regions,
    )
    from pwtf.twin.load import twin_as_world

    world = twin_as_world(twin)
    if not objects:  # views around whatever stands on the table
        world.objects += [
            schemas.WorldObject(
                f"candidate_{c.index}",
                "candidate",
                "static",
                "",
                Pose(c.centroid.tolist()),
                schemas.Physics(0.0),
            )
            for c in seg.candidates
        ]
    twin.views = standard_views(world, cfg.views)
    return twin, built, stats


def main(
    scene_mesh_ply,
    gaussians_ply,
    cameras_json,
    instruction: str,
    critic,
    out_dir,
    cfg: ReconstructConfig | None = None,
    robot: RobotSpec | None = None,
    scene: str = "",
    ground_truth_world=None,
    segmentation=None,
    pictures=None,
) -> Path:
    """Segment the scene mesh, build the twin and write ``out_dir`` atomically; return twin.json.

    ``gaussians_ply`` may be None (no splats: the twin has collision and visual meshes only).
    ``cameras_json`` (may be None) gives the keyframe for naming and keyframe clicks.
    ``robot``: the scene's robot mount (scene.json); None uses the config's.
    ``ground_truth_world``: a synthetic world.json, read **only** for metrics.json.
    ``segmentation``: the segment stage's objects.json; None segments the mesh here (with
    ``cfg.segment``, ``instruction`` and ``critic``).
    ``pictures``: ``f(folder, twin_json, gaussians, cameras)`` called on the finished twin before
    it is renamed into place (extra pictures; a failure leaves no partial twin).
    """
    cfg = cfg or ReconstructConfig()
    try:
        cfg.validate()
    except ValueError as exc:
        raise StageError(STAGE, str(exc), None, "fix the twin config") from exc
    t0 = time.perf_counter()
    mesh = load_mesh(scene_mesh_ply)
    cams = schemas.load(cameras_json, schemas.Cameras, stage=SEG_STAGE) if cameras_json else None
    gaussians = None
    if gaussians_ply:
        from pwtf.splat.ply import read_ply

        gaussians = read_ply(gaussians_ply)
    if segmentation is not None:
        from pwtf.segment.stage import load_segmentation

        seg = load_segmentation(segmentation, mesh)
    else:
        seg = segment(mesh, instruction, critic, cfg.segment, cams, path=scene_mesh_ply)
    t_seg = time.perf_counter() - t0
    out_dir = Path(out_dir)
    with atomic_path(out_dir, STAGE) as tmp:
        tmp.mkdir(parents=True)
        twin, built, stats = build_twin(seg, gaussians, tmp, scene or out_dir.name, cfg, robot)
        from PIL import Image

        if seg.renders:
            Image.fromarray(picture(seg, cfg.segment.preview_views)).save(tmp / "segmentation.png")
        elif segmentation is not None and (Path(segmentation).parent / "segmentation.png").is_file():
            shutil.copyfile(Path(segmentation).parent / "segmentation.png", tmp / "segmentation.png")
        schemas.save(tmp / "twin.json", twin, stage=STAGE)
        if pictures is not None:
            pictures(tmp, tmp / "twin.json", gaussians, cams)
        metrics = {
            "objects": len(built),
            "candidates": len(seg.candidates),
            "naming": seg.naming,
            "segment_timings_s": seg.timings,
            "segment_s": t_seg,
            **stats,
        }
        if ground_truth_world is not None:
            metrics["ground_truth"] = object_metrics(seg, built, ground_truth_world)
            metrics["settle"] = settle_metrics(tmp / "twin.json")
        metrics["total_s"] = time.perf_counter() - t0
        write_json(tmp / "metrics.json", metrics, STAGE)
    return out_dir / "twin.json"


# ----------------------------------------------------------------------------- metrics (ground truth)


def _occupancy(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    import open3d as o3d
    import open3d.core as o3c

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3c.Tensor(np.asarray(mesh.vertices, np.float32)), o3c.Tensor(np.asarray(mesh.faces, np.uint32))
    )
    return scene.compute_occupancy(o3c.Tensor(points.astype(np.float32))).numpy() > 0.5


def object_metrics(seg: Segmentation, built: list[BuiltObject], world_json, voxel: float = 0.002) -> dict:
    """Per object against the true object (its visual geometry, as twin_metrics): F-score@5 mm (closed mesh and segmented surface),
    volumetric IoU (objects above 4 cm), centroid error, volume error."""
    from pwtf.mesh.metrics import surface_metrics
    from pwtf.twin.metrics import true_reference, true_solid

    out = {}
    for k, b in enumerate(built):
        gt, _ = true_reference(world_json, b.name)
        if gt is None:
            out[b.name] = {"note": "no ground-truth object of this name"}
            continue
        lo, hi = gt.bounds[0] - 0.03, gt.bounds[1] + 0.03
        own = b.segmented if b.segmented is not None else seg.object_mesh(k)
        seg_m = surface_metrics(own, gt, (lo, hi), count=20_000)
        if b.flat:
            w = gt.area_faces[:, None]
            true_c = (gt.triangles_center * w).sum(0) / w.sum()
            out[b.name] = {
                "fscore_5mm_segmented_surface": seg_m["fscore"],
                "precision_segmented_surface": seg_m["precision"],
                "recall_segmented_surface": seg_m["recall"],
                "centroid_error_mm": float(np.linalg.norm((b.com - true_c)[:2]) * 1000),
                "flat": True,
            }
            continue
        closed = surface_metrics(b.solid.mesh, gt, (lo, hi), count=20_000)
        glo = np.minimum(gt.bounds[0], b.solid.mesh.bounds[0]) - voxel
        ghi = np.maximum(gt.bounds[1], b.solid.mesh.bounds[1]) + voxel
        axes = [np.arange(glo[i], ghi[i], voxel) + voxel / 2 for i in range(3)]
        pts = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        occ_gt, true_vol, true_c = true_solid(gt, pts, voxel)
        occ_pred = _occupancy(b.solid.mesh, pts)
        m = {
            "fscore_5mm": closed["fscore"],
            "chamfer_mm": closed["chamfer_mm"],
            "fscore_5mm_segmented_surface": seg_m["fscore"],
            "precision_segmented_surface": seg_m["precision"],
            "recall_segmented_surface": seg_m["recall"],
            "centroid_error_mm": float(np.linalg.norm(b.solid.centroid - true_c) * 1000),
            "volume_m3": b.solid.volume,
            "true_volume_m3": true_vol,
            "volume_error_pct": float(100 * (b.solid.volume - true_vol) / true_vol),
            "extent_m": float(np.ptp(gt.vertices, axis=0).max()),
        }
        if m["extent_m"] > 0.04:
            inter, union = int((occ_gt & occ_pred).sum()), int((occ_gt | occ_pred).sum())
            m["volume_iou"] = inter / max(union, 1)
        out[b.name] = m
    return out


def settle_metrics(twin_json) -> dict:
    """Load the twin with the Franka and settle it: displacement per object, mm."""
    from pwtf.twin.load import load

    tw = load(twin_json)
    try:
        return dict(tw.settle_stats)
    finally:
        tw.close()
