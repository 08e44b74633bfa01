"""Ground-truth worlds in pybullet: procedural assets, layouts, loading, settling, state snapshots.

A world is fully described by ``world.json`` (:class:`pwtf.schemas.World`) and the asset files it
points to. :func:`build_world` is the one loader: the scan renders what it builds, scoring executes
plans in it, and the ground-truth twin exporter reads the same file.

Masses, frictions and damping are drawn per seed and live only in world.json; URDFs carry unit
placeholder masses that :func:`build_world` replaces.
"""

from __future__ import annotations

import math
from collections import OrderedDict, deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pybullet as p
import pybullet_data
import trimesh

from pwtf import board as board_mod
from pwtf.io import StageError
from pwtf.schemas import BreakableJoint, Joint, Physics, Pose, World, WorldObject
from pwtf.synth import meshes as M
from pwtf.synth.textures import make_texture, save_png

TIME_STEP = 1.0 / 240.0
"""Simulation step, seconds (pybullet's default, which its solver is tuned for)."""

TABLE_CENTER = (0.3, 0.0)
"""Table centre in the table frame (x, y); the board sits near one corner of the top."""

WORKSPACE = (0.34, 0.86, -0.2, 0.25)
"""(x_min, x_max, y_min, y_max) where task objects are placed: beside the board, in reach."""

ROBOT_BASE = Pose([0.6, -0.5, 0.0], [0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)])
"""Franka base: at the near edge of the table, facing +y, the workspace in front of it."""


# ----------------------------------------------------------------------------- assets


class AssetWriter:
    """Writes each object's URDF, textured OBJ, texture PNG and watertight mesh under ``root``.

    Paths handed back are relative to ``root`` (the folder of world.json).
    """

    def __init__(self, root: Path, subdir: str = "objects"):
        self.root = Path(root)
        self.subdir = subdir

    def folder(self, name: str) -> Path:
        d = self.root / self.subdir / name
        d.mkdir(parents=True, exist_ok=True)
        return d

    def rel(self, path: Path) -> str:
        return str(Path(path).relative_to(self.root))

    def textured_obj(
        self, name: str, part: str, mesh, texture: np.ndarray, uv="box", extent=None, max_edge: float = 0.0
    ) -> str:
        """Write ``part``.obj/.mtl/.png in the object's folder; return the OBJ file name.

        ``max_edge`` > 0 cuts faces into triangles no longer than that (TinyRenderer's texture
        lookup is perspective-correct, measured, so big faces are fine by default).
        """
        d = self.folder(name)
        save_png(d / f"{part}.png", texture)
        if max_edge > 0:
            mesh = M.subdivide(mesh, max_edge)
        if uv == "planar":
            corners, uvs, normals = M.planar_uv(mesh, extent)
        else:
            corners, uvs, normals = M.box_uv(mesh)
        M.write_obj(d / f"{part}.obj", corners, uvs, normals, f"{part}.png")
        return f"{part}.obj"

    def surface(self, name: str, mesh) -> str:
        """The watertight surface mesh for metrics (plain OBJ, URDF base frame)."""
        path = self.folder(name) / "surface.obj"
        mesh.export(path)
        return self.rel(path)

    def urdf(self, name: str, links, joints=()) -> str:
        path = self.folder(name) / f"{name}.urdf"
        M.write_urdf(path, name, links, joints)
        return self.rel(path)


def yaw_quat(yaw: float) -> list[float]:
    return [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]


def draw_physics(rng: np.random.Generator, mass_range, friction_range=(0.6, 1.0)) -> Physics:
    """Per-seed physical parameters (the twin must estimate or guess these)."""
    return Physics(
        mass=float(rng.uniform(*mass_range)),
        lateral_friction=float(rng.uniform(*friction_range)),
        spinning_friction=float(rng.uniform(0.001, 0.005)),
        rolling_friction=float(rng.uniform(0.0001, 0.0005)),
        restitution=0.0,
        linear_damping=float(rng.uniform(0.02, 0.08)),
        angular_damping=float(rng.uniform(0.02, 0.08)),
    )


def make_table(assets: AssetWriter, rng: np.random.Generator, size=(1.2, 0.9)) -> WorldObject:
    """A thick textured slab with its top at z = 0."""
    half = (size[0] / 2, size[1] / 2, 0.025)
    box = M.Box((0.0, 0.0, -half[2]), half)
    mesh = M.boxes_mesh([box])
    tex = make_texture(rng, 1280, base_rgb=rng.uniform(0.35, 0.65, 3), spread=0.45, shapes=1500)
    # The whole texture on the top face (the only face the scan sees): ~1 mm per texel.
    extent = (-half[0], half[0], -half[1], half[1])
    obj = assets.textured_obj("table", "visual", mesh, tex, uv="planar", extent=extent)
    link = M.LinkSpec("table", obj, collision=[box], inertia=M.box_inertia(half))
    return WorldObject(
        name="table",
        role="table",
        kind="static",
        urdf=assets.urdf("table", [link]),
        pose=Pose([TABLE_CENTER[0], TABLE_CENTER[1], 0.0]),
        physics=Physics(mass=0.0, lateral_friction=0.8),
        mesh=assets.surface("table", mesh),
    )


def make_board(assets: AssetWriter, spec: board_mod.BoardSpec) -> WorldObject:
    """The printed chessboard: a visual-only quad just above the table top, origin at the origin."""
    x0, x1, y0, y1 = spec.extent()
    # The printed surface is z = 0 by convention; 0.05 mm above the table is enough to win the
    # depth test and shifts corners by < 0.05 px (0.4 mm gave a visible 0.2 px bias at 640x480).
    thick = 0.00005
    box = M.Box(((x0 + x1) / 2, (y0 + y1) / 2, thick / 2), ((x1 - x0) / 2, (y1 - y0) / 2, thick / 2))
    mesh = M.boxes_mesh([box])
    # Keep only the top face: a single textured quad mapped exactly onto the printed extent.
    top = mesh.face_normals[:, 2] > 0.5
    mesh.update_faces(top)
    mesh.remove_unreferenced_vertices()
    gray = board_mod.board_image(spec, px_per_square=128)
    tex = np.repeat(gray[..., None], 3, axis=2)
    obj = assets.textured_obj("board", "visual", mesh, tex, uv="planar", extent=(x0, x1, y0, y1))
    link = M.LinkSpec("board", obj, visual_only=True)
    return WorldObject(
        name="board",
        role="board",
        kind="static",
        urdf=assets.urdf("board", [link]),
        pose=Pose([0.0, 0.0, 0.0]),
        physics=Physics(mass=0.0),
    )


@dataclass
class Placed:
    """A task object before placement: its asset, footprint and the height of its base frame."""

    obj: WorldObject
    radius: float
    """Radius of a circle in the table plane that contains the object at any yaw."""
    z: float
    """Height of the base frame when the object rests on the table."""
    yaw_range: tuple[float, float] = (-math.pi, math.pi)


def make_cucumber(assets: AssetWriter, rng: np.random.Generator, name="cucumber") -> Placed:
    length = float(rng.uniform(0.13, 0.16))
    radius = float(rng.uniform(0.017, 0.021))
    squash = float(rng.uniform(0.85, 0.95))
    mesh = M.cucumber_mesh(length, radius, bend=float(rng.uniform(0.0, 0.006)), squash=squash)
    green = np.array([0.15, 0.45, 0.12]) + rng.uniform(-0.05, 0.05, 3)
    tex = make_texture(rng, 512, base_rgb=green, spread=0.18, shapes=160, stripes=int(rng.integers(5, 9)))
    obj = assets.textured_obj(name, "visual", mesh, tex)
    ext = mesh.extents
    link = M.LinkSpec(name, obj, inertia=M.box_inertia(ext / 2))
    wo = WorldObject(
        name=name,
        role="movable",
        kind="movable",
        urdf=assets.urdf(name, [link]),
        pose=Pose([0, 0, 0]),
        physics=draw_physics(rng, (0.08, 0.16), (0.7, 1.0)),
        mesh=assets.surface(name, mesh),
    )
    return Placed(wo, radius=float(np.linalg.norm(ext[:2]) / 2), z=float(-mesh.bounds[0][2]))


def basket_boxes(inner_x, inner_y, height, wall, floor) -> list[M.Box]:
    """Floor plate plus four walls, base frame at the bottom centre."""
    ox, oy = inner_x / 2 + wall, inner_y / 2 + wall
    hz = (height - floor) / 2
    zc = floor + hz
    return [
        M.Box((0, 0, floor / 2), (ox, oy, floor / 2)),
        M.Box((ox - wall / 2, 0, zc), (wall / 2, oy, hz)),
        M.Box((-ox + wall / 2, 0, zc), (wall / 2, oy, hz)),
        M.Box((0, oy - wall / 2, zc), (ox - wall, wall / 2, hz)),
        M.Box((0, -oy + wall / 2, zc), (ox - wall, wall / 2, hz)),
    ]


def make_basket(assets: AssetWriter, rng: np.random.Generator, name="basket") -> tuple[Placed, dict]:
    """An open box; the task goal needs its inner size, floor and rim heights."""
    inner_x, inner_y = float(rng.uniform(0.20, 0.24)), float(rng.uniform(0.14, 0.17))
    height, wall, floor = float(rng.uniform(0.055, 0.07)), 0.008, 0.006
    boxes = basket_boxes(inner_x, inner_y, height, wall, floor)
    mesh = M.boxes_mesh(boxes)
    tex = make_texture(
        rng, 1024, base_rgb=rng.uniform([0.45, 0.3, 0.15], [0.7, 0.5, 0.3]), spread=0.4, shapes=400
    )
    obj = assets.textured_obj(name, "visual", mesh, tex)
    half = (inner_x / 2 + wall, inner_y / 2 + wall, height / 2)
    link = M.LinkSpec(name, obj, collision=boxes, inertia=M.box_inertia(half))
    wo = WorldObject(
        name=name,
        role="container",
        kind="movable",
        urdf=assets.urdf(name, [link]),
        pose=Pose([0, 0, 0]),
        physics=draw_physics(rng, (0.4, 0.7), (0.7, 1.0)),
        mesh=assets.surface(name, mesh),
    )
    dims = {"inner_half_extents": [inner_x / 2, inner_y / 2], "floor_z": floor, "rim_z": height}
    return Placed(wo, radius=math.hypot(half[0], half[1]), z=0.0), dims


def make_keyboard(assets: AssetWriter, rng: np.random.Generator, name="keyboard") -> tuple[Placed, dict]:
    """A keyboard base with a spacebar on a sprung prismatic joint (travel downwards)."""
    bx, by, bz = float(rng.uniform(0.34, 0.38)), float(rng.uniform(0.12, 0.14)), 0.018
    travel = 0.004
    sb_half = (float(rng.uniform(0.045, 0.055)), 0.009, 0.004)
    sb_y = -by / 2 + 0.022  # spacebar row near the front edge (-y, facing the robot)
    base_boxes = [M.Box((0, 0, bz / 2), (bx / 2, by / 2, bz / 2))]
    # Key caps as visual bumps on the base (no collision: the fingers only ever meet the spacebar).
    caps = []
    kw, gap = 0.016, 0.003
    for row in range(4):
        yc = sb_y + (row + 1) * (kw + gap)
        n = int((bx - 0.02) // (kw + gap))
        for k in range(n):
            xc = -bx / 2 + 0.01 + (k + 0.5) * (kw + gap)
            caps.append(M.Box((xc, yc, bz + 0.004), (kw / 2, kw / 2, 0.004)))
    base_mesh = M.boxes_mesh(base_boxes + caps)
    tex = make_texture(rng, 1024, base_rgb=rng.uniform(0.1, 0.35, 3), spread=0.35, shapes=500)
    base_obj = assets.textured_obj(name, "visual", base_mesh, tex)
    sb_box = M.Box((0, 0, 0), sb_half)
    sb_mesh = M.boxes_mesh([sb_box])
    sb_tex = make_texture(rng, 256, base_rgb=rng.uniform(0.6, 0.9, 3), spread=0.3, shapes=60)
    sb_obj = assets.textured_obj(name, "spacebar", sb_mesh, sb_tex)
    # Spacebar centre at rest: its bottom clears the base top by the travel plus 1 mm.
    sb_z = bz + travel + 0.001 + sb_half[2]
    links = [
        M.LinkSpec("base", base_obj, collision=base_boxes, inertia=M.box_inertia((bx / 2, by / 2, bz / 2))),
        M.LinkSpec("spacebar", sb_obj, collision=[sb_box], mass=0.01, inertia=M.box_inertia(sb_half, 0.01)),
    ]
    jspec = M.JointSpec(
        "spacebar_joint",
        "prismatic",
        "base",
        "spacebar",
        (0.0, sb_y, sb_z),
        axis=(0, 0, 1),
        lower=-travel,
        upper=0.0,
        effort=50.0,
        velocity=0.5,
    )
    stiffness = float(rng.uniform(150.0, 250.0))
    joint = Joint(
        name="spacebar_joint",
        type="prismatic",
        axis=[0.0, 0.0, 1.0],
        lower=-travel,
        upper=0.0,
        stiffness=stiffness,
        damping=float(rng.uniform(0.5, 1.5)),
        rest=0.002,
        link="spacebar",
    )
    surface = M.boxes_mesh(base_boxes + [M.Box((0, sb_y, sb_z), sb_half)])
    wo = WorldObject(
        name=name,
        role="keyboard",
        kind="articulated",
        urdf=assets.urdf(name, links, [jspec]),
        pose=Pose([0, 0, 0]),
        physics=draw_physics(rng, (0.6, 0.9), (0.8, 1.0)),
        mesh=assets.surface(name, surface),
        joints=[joint],
        links={"spacebar": "spacebar"},
    )
    info = {
        "joint": f"{name}/spacebar_joint",
        "travel": travel,
        "spacebar_offset": [0.0, sb_y, sb_z + sb_half[2]],
    }
    return Placed(wo, radius=math.hypot(bx, by) / 2, z=0.0, yaw_range=(-0.35, 0.35)), info


def make_distractor(assets: AssetWriter, rng: np.random.Generator, index: int) -> Placed:
    """A small box or upright cylinder with its own texture."""
    name = f"distractor_{index}"
    if rng.random() < 0.5:
        half = tuple(float(v) for v in rng.uniform([0.02, 0.02, 0.015], [0.04, 0.035, 0.04]))
        mesh = M.boxes_mesh([M.Box((0, 0, 0), half)])
        coll, radius, inertia = [M.Box((0, 0, 0), half)], math.hypot(half[0], half[1]), M.box_inertia(half)
        z = half[2]
    else:
        r, h = float(rng.uniform(0.02, 0.035)), float(rng.uniform(0.04, 0.09))
        mesh = trimesh.creation.cylinder(radius=r, height=h, sections=32)
        coll, radius, inertia, z = [], r, M.box_inertia((r, r, h / 2)), h / 2
    tex = make_texture(rng, 512, spread=0.7, shapes=200)
    obj = assets.textured_obj(name, "visual", mesh, tex)
    link = M.LinkSpec(name, obj, collision=coll, inertia=inertia)
    wo = WorldObject(
        name=name,
        role="distractor",
        kind="movable",
        urdf=assets.urdf(name, [link]),
        pose=Pose([0, 0, 0]),
        physics=draw_physics(rng, (0.05, 0.3)),
        mesh=assets.surface(name, mesh),
    )
    return Placed(wo, radius=radius, z=z)


def place(
    rng: np.random.Generator,
    items: list[Placed],
    region=WORKSPACE,
    keep_out=(),
    margin: float = 0.015,
    tries: int = 300,
    restarts: int = 100,
) -> None:
    """Rejection-sample non-overlapping poses (circles in the table plane) inside ``region``.

    ``keep_out`` holds (x_min, x_max, y_min, y_max) rectangles to avoid (the board). When an item
    finds no room, the whole layout starts again: an early item can block every later spot.
    """
    for _ in range(restarts):
        spots = _try_place(rng, items, region, keep_out, margin, tries)
        if spots is not None:
            break
    else:
        raise StageError(
            "scan",
            f"could not place {[it.obj.name for it in items]} without overlap",
            None,
            "use fewer distractors or a larger workspace",
        )
    for it, (x, y) in zip(items, spots):
        yaw = rng.uniform(*it.yaw_range)
        # 1 mm above the table so nothing starts in contact; settle() lets it drop.
        it.obj.pose = Pose([float(x), float(y), it.z + 0.001], yaw_quat(yaw))


def _try_place(rng, items, region, keep_out, margin, tries):
    x0, x1, y0, y1 = region
    done: list[tuple[float, float, float]] = []
    for it in items:
        for _ in range(tries):
            x = rng.uniform(x0 + it.radius, x1 - it.radius)
            y = rng.uniform(y0 + it.radius, y1 - it.radius)
            if any(math.hypot(x - a, y - b) < it.radius + r + margin for a, b, r in done):
                continue
            if any(
                kx0 - it.radius < x < kx1 + it.radius and ky0 - it.radius < y < ky1 + it.radius
                for kx0, kx1, ky0, ky1 in keep_out
            ):
                continue
            break
        else:
            return None
        done.append((x, y, it.radius))
    return [(x, y) for x, y, _ in done]


# ----------------------------------------------------------------------------- loading


@dataclass
class Spring:
    body: int
    index: int
    stiffness: float
    damping: float
    rest: float


SEAT_TOLERANCE = (0.001, 0.05)
"""A breakable joint's child within this distance (m) and angle (rad) of its connected pose is
seated. Only the fallback for an outside change of state that no saved joint record describes (a
reset pose by hand, a state saved without :meth:`LoadedWorld.joint_states`): then it is connected
again if seated, else not. A restored saved state gets back exactly the joint state saved with it."""

JOINT_MEMORY = 64
"""Saved joint records a :class:`Breakable` keeps in memory (the newest), to recognise restored states."""

JOINTS_SUFFIX = ".joints.json"
"""The file beside a saved ``.bullet`` state that holds its break-away joints (see :func:`save_joint_states`)."""

JAMMED = (0.003, 0.15)
"""A connected child this far (m) or this much turned (rad) from its seat is being shoved, not
pulled: its pull does not count towards the break. A constraint yields under a shove by a heavy
body (the arm) that a socket's walls would take: on unplug_charger_s0's default twin the fingers
pushed the charger sideways with 150-240 N, it turned 0.2-0.5 rad and moved 5 mm in its seat, and
the constraint force of that yield read as a pull and broke the joint with nothing pulling. Pulled
out by the gripper in the ground-truth twin, it had moved 0.8 mm and turned 0.04 rad at the break.
It stays jammed until back in its seat (:data:`SEAT_TOLERANCE`): a constraint springing back from a
0.15 rad twist pulled 38 N with the fingers pushing 5 N (seed 4 there)."""

MAX_FORCE_FACTOR = 20.0
"""A breakable joint's constraint may apply up to this multiple of its break force (it must be able
to carry more than the break force, or it would yield instead of breaking)."""


@dataclass
class Breakable:
    """A :class:`pwtf.schemas.BreakableJoint` in a loaded world: a pybullet ``JOINT_FIXED``
    constraint while connected, removed once the pull, averaged over ``spec.filter_steps`` steps,
    exceeds ``spec.break_force``.

    The pull is the force the constraint carries to hold the child, projected on ``spec.axis``
    (parent frame; a push into the socket or sideways does not count), or its magnitude without an
    axis. Once broken it stays broken while the simulation runs: a plug dropped back into its socket
    is not plugged in again. pybullet's saved states do not hold user constraints, so the joint's
    own state (connected or broken, the pull filter) is saved beside them (:meth:`snapshot`, via
    :meth:`LoadedWorld.joint_states` / :func:`save_joint_states`) and remembered by the child's and
    parent's exact poses and velocities. Before each step the child's state is compared with the one
    after the last step; when something outside the simulation changed it (``restoreState``,
    ``resetBasePositionAndOrientation``) the joint takes the saved record of the restored state when
    there is one (a connected joint is re-created at its seat pose, however far a push had moved
    the child), and only otherwise is re-derived from geometry: connected if the child is seated
    (:data:`SEAT_TOLERANCE`), else not.
    """

    key: str
    """'child/name'."""
    spec: BreakableJoint
    parent: tuple[int, int]
    """(body, link index; -1 = base) of the parent."""
    child: tuple[int, int]
    constraint: int | None = None
    broke_at: int | None = None
    """:attr:`LoadedWorld.step_count` at the step whose pull broke it; None until then and again
    whenever it is connected anew (a restored state from before the break)."""
    pull: float = 0.0
    """The averaged pull after the last step, newtons."""
    history: deque = field(default_factory=deque)
    last: tuple | None = None
    saved: OrderedDict = field(default_factory=OrderedDict)
    """Signature (:meth:`_signature`) of a saved state -> its joint record (:meth:`snapshot`)."""
    jammed: bool = False
    """Shoved out of its seat (:data:`JAMMED`) and not back in it since: its pull does not count."""
    collisions_off: bool = False
    """The child and parent do not collide now: ``spec.collide_connected`` is False and the joint
    is connected, or broke and the two still touch (turned back on when they come apart: turning it
    on with the two inside each other would fling the child out)."""

    @property
    def connected(self) -> bool:
        return self.constraint is not None

    def _link_pose(self, cid: int, body: int, link: int):
        if link < 0:
            pos, quat = p.getBasePositionAndOrientation(body, physicsClientId=cid)
            inertial = p.getDynamicsInfo(body, -1, physicsClientId=cid)[3:5]
            return p.multiplyTransforms(pos, quat, *p.invertTransform(*inertial))
        s = p.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=cid)
        return s[4], s[5]

    def _signature(self, cid: int) -> tuple:
        out = []
        for body, link in (self.child, self.parent):
            if link < 0:
                pos, quat = p.getBasePositionAndOrientation(body, physicsClientId=cid)
                vel = p.getBaseVelocity(body, physicsClientId=cid)
            else:
                s = p.getLinkState(body, link, computeLinkVelocity=True, physicsClientId=cid)
                pos, quat, vel = s[0], s[1], (s[6], s[7])
            out += [*pos, *quat, *vel[0], *vel[1]]
        return tuple(out)

    def seat_error(self, cid: int) -> tuple[float, float]:
        """(distance m, angle rad) of the child from its connected pose."""
        ppos, pquat = self._link_pose(cid, *self.parent)
        want = p.multiplyTransforms(ppos, pquat, self.spec.pose.position, self.spec.pose.quaternion)
        cpos, cquat = self._link_pose(cid, *self.child)
        dpos, dquat = p.multiplyTransforms(*p.invertTransform(*want), cpos, cquat)
        return float(np.linalg.norm(dpos)), 2 * math.acos(min(1.0, abs(dquat[3])))

    def _frame(self, cid: int, body: int, link: int, pos, quat):
        """A pose in a link's URDF frame as a pose in its centre-of-mass frame (what pybullet wants)."""
        inertial = p.getDynamicsInfo(body, link, physicsClientId=cid)[3:5]
        return p.multiplyTransforms(*p.invertTransform(*inertial), pos, quat)

    def connect(self, cid: int) -> None:
        if self.constraint is not None:
            return
        ppos, pquat = self._frame(cid, *self.parent, self.spec.pose.position, self.spec.pose.quaternion)
        cpos, cquat = self._frame(cid, *self.child, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0])
        self.constraint = p.createConstraint(
            self.parent[0],
            self.parent[1],
            self.child[0],
            self.child[1],
            p.JOINT_FIXED,
            [0.0, 0.0, 0.0],
            ppos,
            cpos,
            parentFrameOrientation=pquat,
            childFrameOrientation=cquat,
            physicsClientId=cid,
        )
        p.changeConstraint(
            self.constraint, maxForce=MAX_FORCE_FACTOR * self.spec.break_force, physicsClientId=cid
        )
        if not self.spec.collide_connected:
            self._collide(cid, False)

    def _collide(self, cid: int, on: bool) -> None:
        if on == (not self.collisions_off):
            return
        (pb, pl), (cb, cl) = self.parent, self.child
        p.setCollisionFilterPair(pb, cb, pl, cl, int(on), physicsClientId=cid)
        self.collisions_off = not on

    def _collide_once_apart(self, cid: int) -> None:
        """Broken (or free) with collisions off: turn them back on once child and parent are apart."""
        if self.constraint is None and self.collisions_off:
            (pb, pl), (cb, cl) = self.parent, self.child
            if not p.getClosestPoints(pb, cb, 0.0, pl, cl, physicsClientId=cid):
                self._collide(cid, True)

    def disconnect(self, cid: int) -> None:
        if self.constraint is not None:
            p.removeConstraint(self.constraint, physicsClientId=cid)
            self.constraint = None

    def sync(self, cid: int) -> None:
        """After an outside change (and at load): the joint state saved with the restored state
        (:meth:`snapshot`) when the child and parent are exactly where a saved state had them, else
        connected if and only if the child is seated."""
        sig = self._signature(cid)
        record = self.saved.get(sig)
        if record is not None:
            self.apply(cid, record, sig)
            return
        dist, ang = self.seat_error(cid)
        if dist <= SEAT_TOLERANCE[0] and ang <= SEAT_TOLERANCE[1]:
            self.disconnect(cid)  # anew: nothing carried over from the simulation before the change
            self.connect(cid)
            self.broke_at = None  # a state from before the break (or plugged in by hand)
        else:
            self.disconnect(cid)
            self._collide_once_apart(cid)
        self.history = deque([0.0] * self.spec.filter_steps, maxlen=self.spec.filter_steps)
        self.pull = 0.0
        self.jammed = False
        self.last = sig

    def _remember(self, sig: tuple, record: dict) -> None:
        self.saved[sig] = record
        self.saved.move_to_end(sig)
        while len(self.saved) > JOINT_MEMORY:
            self.saved.popitem(last=False)

    def snapshot(self, cid: int) -> dict:
        """The joint's state now, to save beside a simulator state (JSON-safe): connected, the step
        it broke at, the pull filter, and the signature it is recognised by after a restore. Also
        remembered, so restoring that simulator state in this client brings it back."""
        sig = self._signature(cid)
        record = dict(
            connected=self.connected,
            broke_at=self.broke_at,
            history=[float(v) for v in self.history],
            pull=float(self.pull),
            collisions_off=bool(self.collisions_off),
            jammed=bool(self.jammed),
            signature=[float(v) for v in sig] if all(math.isfinite(v) for v in sig) else None,
        )
        self._remember(sig, record)
        return record

    def apply(self, cid: int, record: dict, sig: tuple | None = None) -> None:
        """Put the joint in a saved state (:meth:`snapshot`), the simulator already restored to the
        state it was saved with. A connected joint is re-created at its seat pose (the constraint it
        had), wherever the child is; a broken or free one is removed."""
        self.disconnect(cid)
        if record["connected"]:
            self.connect(cid)
        else:
            self._collide(cid, not record.get("collisions_off", False))
        self.broke_at = record.get("broke_at")
        n = self.spec.filter_steps
        history = [float(v) for v in record.get("history", [])][-n:]
        self.history = deque([0.0] * (n - len(history)) + history, maxlen=n)
        self.pull = float(record.get("pull", 0.0))
        self.jammed = bool(record.get("jammed", False))
        self.last = self._signature(cid) if sig is None else sig
        self._remember(self.last, record)

    def before_step(self, cid: int) -> None:
        if self.last is None or self._signature(cid) != self.last:
            self.sync(cid)

    def after_step(self, cid: int, step: int) -> None:
        if self.constraint is not None:
            force = np.asarray(p.getConstraintState(self.constraint, physicsClientId=cid)[:3])
            if self.spec.axis:
                _, pquat = self._link_pose(cid, *self.parent)
                axis = np.asarray(p.getMatrixFromQuaternion(pquat)).reshape(3, 3) @ self.spec.axis
                # The constraint reports the force the child pulls on it with (world frame).
                value = float(force @ axis)
            else:
                value = float(np.linalg.norm(force))
            dist, ang = self.seat_error(cid)
            if dist > JAMMED[0] or ang > JAMMED[1]:
                self.jammed = True
            elif dist <= SEAT_TOLERANCE[0] and ang <= SEAT_TOLERANCE[1]:
                self.jammed = False
            if self.jammed:
                value = min(value, 0.0)
            self.history.append(value)
            self.pull = float(np.mean(self.history))
            if self.pull > self.spec.break_force:
                self.disconnect(cid)
                self.broke_at = step
        self._collide_once_apart(cid)
        self.last = self._signature(cid)


@dataclass
class LoadedWorld:
    """A world in a pybullet client: body ids and joint indices by name."""

    client: int
    world: World
    bodies: dict[str, int]
    joints: dict[str, tuple[int, int]] = field(default_factory=dict)
    """'object/joint' -> (body id, joint index)."""
    links: dict[str, tuple[int, int]] = field(default_factory=dict)
    """'object/part' -> (body id, link index)."""
    springs: list[Spring] = field(default_factory=list)
    breakables: dict[str, Breakable] = field(default_factory=dict)
    """'child/name' -> a breakable joint (a plug in its socket)."""
    step_count: int = 0
    """Simulation steps taken through :meth:`step` since loading."""
    robot: object | None = None
    """A :class:`pwtf.sim.robot.Franka` when loaded with ``robot=True``."""
    base_state: int | None = None
    """pybullet in-memory state of the world as built, saved before any collision detection ran (so
    it holds no contact points): the compact states of :mod:`pwtf.sim.state` are restored over it,
    so a rollout from one starts with no contact points left from what the client simulated."""

    def names(self) -> dict[int, str]:
        out = {b: n for n, b in self.bodies.items()}
        if self.robot is not None:
            out[self.robot.body] = "robot"
        return out

    def step(self, n: int = 1) -> None:
        """Advance the simulation, applying the joint springs before every step and breaking the
        breakable joints pulled too hard after it."""
        for _ in range(n):
            apply_springs(self)
            for b in self.breakables.values():
                b.before_step(self.client)
            p.stepSimulation(physicsClientId=self.client)
            self.step_count += 1
            for b in self.breakables.values():
                b.after_step(self.client, self.step_count)

    def broken(self) -> dict[str, int | None]:
        """'child/name' -> the step count at which a pull broke it, None while it was not."""
        return {k: b.broke_at for k, b in self.breakables.items()}

    def joint_states(self) -> dict[str, dict]:
        """The break-away joints' state now ('child/name' -> :meth:`Breakable.snapshot`), to keep with
        a simulator state saved now (``p.saveState`` / ``p.saveBullet``, which drop constraints).
        Restoring that state in this client then restores these by themselves (before the next
        step); in another client, pass them to :meth:`restore_joint_states` after restoring."""
        return {k: b.snapshot(self.client) for k, b in self.breakables.items()}

    def restore_joint_states(self, records: dict[str, dict]) -> None:
        """Right after restoring a simulator state: the joints saved with it (:meth:`joint_states`).
        A record whose signature does not match the restored state (it belongs to another state),
        or a joint without a record, falls back to :meth:`Breakable.sync`."""
        for key, b in self.breakables.items():
            record = records.get(key)
            sig = b._signature(self.client)
            want = None if record is None else record.get("signature")
            if want is not None and len(want) == len(sig) and np.allclose(want, sig, rtol=0.0, atol=1e-9):
                b.apply(self.client, record, sig)
            else:
                b.sync(self.client)

    def save_state(self) -> int:
        """``p.saveState`` with the break-away joints remembered (see :meth:`joint_states`)."""
        self.joint_states()
        return p.saveState(physicsClientId=self.client)


def apply_springs(lw: LoadedWorld) -> None:
    """Spring-damper return on sprung joints (pybullet has no joint springs of its own)."""
    for s in lw.springs:
        q, qd = p.getJointState(s.body, s.index, physicsClientId=lw.client)[:2]
        force = -s.stiffness * (q - s.rest) - s.damping * qd
        p.setJointMotorControl2(s.body, s.index, p.TORQUE_CONTROL, force=force, physicsClientId=lw.client)


def _resolve(base_dir: Path, rel: str) -> str:
    path = (base_dir / rel).resolve()
    if not path.is_file():
        raise StageError(
            "world", f"asset '{rel}' is missing", path, "re-run the scan stage to regenerate the world"
        )
    return str(path)


def _apply_physics(client: int, body: int, link: int, ph: Physics) -> None:
    info = p.getDynamicsInfo(body, link, physicsClientId=client)
    kw = dict(
        lateralFriction=ph.lateral_friction,
        spinningFriction=ph.spinning_friction,
        rollingFriction=ph.rolling_friction,
        restitution=ph.restitution,
        linearDamping=ph.linear_damping,
        angularDamping=ph.angular_damping,
    )
    if ph.mass > 0 and info[0] > 0:
        # URDF masses are placeholders: scale the inertia with the real mass.
        kw["mass"] = ph.mass
        kw["localInertiaDiagonal"] = [v * ph.mass / info[0] for v in info[2]]
    p.changeDynamics(body, link, physicsClientId=client, **kw)


def new_client(gui: bool = False) -> int:
    cid = p.connect(p.GUI if gui else p.DIRECT)
    p.setGravity(0, 0, -9.81, physicsClientId=cid)
    p.setTimeStep(TIME_STEP, physicsClientId=cid)
    p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=cid)
    return cid


def build_world(
    world: World | str | Path, client: int, robot: bool = False, base_dir: str | Path | None = None
) -> LoadedWorld:
    """Load a world (a World, or the path of its world.json) into ``client``.

    ``base_dir`` is the folder relative asset paths start from (default: world.json's folder).
    With ``robot=True`` the Franka is added at ``world.robot.base_pose`` in its home configuration.
    """
    from pwtf import schemas

    if not isinstance(world, World):
        path = Path(world)
        base_dir = path.parent if base_dir is None else base_dir
        world = schemas.load(path, World, stage="world")
    if base_dir is None:
        raise StageError("world", "build_world needs base_dir for a World given in memory")
    base_dir = Path(base_dir)
    p.setGravity(0, 0, -9.81, physicsClientId=client)
    p.setTimeStep(TIME_STEP, physicsClientId=client)
    lw = LoadedWorld(client=client, world=world, bodies={})
    flags = p.URDF_USE_INERTIA_FROM_FILE
    for o in world.objects:
        body = p.loadURDF(
            _resolve(base_dir, o.urdf),
            o.pose.position,
            o.pose.quaternion,
            useFixedBase=(o.kind == "static"),
            flags=flags,
            physicsClientId=client,
        )
        lw.bodies[o.name] = body
        _apply_physics(client, body, -1, o.physics)
        # Texture explicitly per link: the OBJ's material texture is not always picked up.
        _apply_textures(client, body, base_dir / Path(o.urdf).parent)
        index = {}
        for j in range(p.getNumJoints(body, physicsClientId=client)):
            info = p.getJointInfo(body, j, physicsClientId=client)
            index[info[1].decode()] = j
            lw.links[f"{o.name}/{info[12].decode()}"] = (body, j)
            p.changeDynamics(body, j, lateralFriction=o.physics.lateral_friction, physicsClientId=client)
        for part, link_name in o.links.items():
            if f"{o.name}/{link_name}" in lw.links:
                lw.links[f"{o.name}/{part}"] = lw.links[f"{o.name}/{link_name}"]
        for jt in o.joints:
            if jt.name not in index:
                raise StageError(
                    "world", f"object '{o.name}': joint '{jt.name}' not in its URDF", base_dir / o.urdf
                )
            j = index[jt.name]
            lw.joints[f"{o.name}/{jt.name}"] = (body, j)
            if jt.stiffness > 0:
                # Free the default velocity motor so only the spring holds the joint.
                p.setJointMotorControl2(body, j, p.VELOCITY_CONTROL, force=0, physicsClientId=client)
                lw.springs.append(Spring(body, j, jt.stiffness, jt.damping, jt.rest))
                p.resetJointState(body, j, min(max(jt.rest, jt.lower), jt.upper), physicsClientId=client)
    for o in world.objects:
        for bj in o.breakable_joints:
            lw.breakables[f"{o.name}/{bj.name}"] = Breakable(
                f"{o.name}/{bj.name}",
                bj,
                _link_of(lw, world, bj.parent, bj.parent_link, base_dir),
                _link_of(lw, world, o.name, bj.link, base_dir),
            )
    for b in lw.breakables.values():
        b.sync(client)
    lw.joint_states()  # remembered: a state saved now (as loaded) restores them
    if robot:
        from pwtf.sim.robot import Franka

        lw.robot = Franka(client, world.robot, step=lw.step)
    lw.base_state = p.saveState(physicsClientId=client)
    return lw


def _link_of(lw: LoadedWorld, world: World, obj: str, link: str, base_dir: Path) -> tuple[int, int]:
    """(body, link index) of an object's link or named part ('' = base), or a StageError."""
    if obj not in lw.bodies:
        raise StageError(
            "world",
            f"breakable joint: object '{obj}' is not in the world (objects: {sorted(lw.bodies)})",
            None,
            "name an existing object as the breakable joint's parent",
        )
    if not link:
        return lw.bodies[obj], -1
    if f"{obj}/{link}" not in lw.links:
        urdf = next(o.urdf for o in world.objects if o.name == obj)
        raise StageError(
            "world", f"breakable joint: object '{obj}' has no link or part '{link}'", base_dir / urdf
        )
    return lw.links[f"{obj}/{link}"]


def _apply_textures(client: int, body: int, folder: Path) -> None:
    for shape in p.getVisualShapeData(body, physicsClientId=client):
        link, mesh_file = shape[1], shape[4].decode()
        if not mesh_file:
            continue
        png = Path(mesh_file).with_suffix(".png")
        if not png.is_file():
            png = folder / Path(mesh_file).with_suffix(".png").name
        if png.is_file():
            tex = p.loadTexture(str(png), physicsClientId=client)
            p.changeVisualShape(
                body, link, textureUniqueId=tex, rgbaColor=[1, 1, 1, 1], physicsClientId=client
            )


def settle(lw: LoadedWorld, max_steps: int = 960, tol: float = 1e-3) -> dict:
    """Step until every movable body is (nearly) at rest; return displacement and penetration.

    Displacement is measured against the poses in world.json, in millimetres.
    """
    start = {
        n: np.array(p.getBasePositionAndOrientation(b, physicsClientId=lw.client)[0])
        for n, b in lw.bodies.items()
    }
    steps = 0
    while steps < max_steps:
        lw.step(24)
        steps += 24
        speeds = [
            np.linalg.norm(p.getBaseVelocity(b, physicsClientId=lw.client)[0]) for b in lw.bodies.values()
        ]
        if steps >= 120 and max(speeds, default=0.0) < tol:
            break
    disp = {
        n: float(
            np.linalg.norm(
                np.array(p.getBasePositionAndOrientation(b, physicsClientId=lw.client)[0]) - start[n]
            )
            * 1000
        )
        for n, b in lw.bodies.items()
    }
    pen = [-c[8] for c in p.getContactPoints(physicsClientId=lw.client)]
    lw.joint_states()  # remembered: the settled state saved next (the twin's state_id) restores them
    return {
        "steps": steps,
        "displacement_mm": disp,
        "displacement_mm_max": max(disp.values(), default=0.0),
        "penetration_mm_max": 1000 * max(pen + [0.0]),
    }


def joints_path(state_file: str | Path) -> Path:
    """Where the break-away joints of a saved ``.bullet`` state live: beside it (:data:`JOINTS_SUFFIX`)."""
    state_file = Path(state_file)
    return state_file.with_name(state_file.name + JOINTS_SUFFIX)


def save_joint_states(lw: LoadedWorld, state_file: str | Path) -> Path | None:
    """Write the break-away joints' state beside ``state_file`` (call with the simulator in the state
    being saved there; before the ``.bullet`` file is replaced, so a reader never pairs a new state
    with old joints). None (and a stale file removed) when the world has no break-away joints."""
    from pwtf.io import write_json

    path = joints_path(state_file)
    if not lw.breakables:
        path.unlink(missing_ok=True)
        return None
    return write_json(path, {"version": 1, "joints": lw.joint_states()}, stage="sim")


def load_joint_states(lw: LoadedWorld, state_file: str | Path) -> bool:
    """Right after ``p.restoreState(fileName=state_file)``: restore the joints saved beside it
    (:func:`save_joint_states`). Without that file (an old state) each joint is re-derived from
    geometry (:meth:`Breakable.sync`). Returns whether saved joints were found."""
    from pwtf.io import read_json

    path = joints_path(state_file)
    if not lw.breakables:
        return False
    if not path.is_file():
        for b in lw.breakables.values():
            b.sync(lw.client)
        return False
    data = read_json(path, stage="sim")
    if not isinstance(data, dict) or not isinstance(data.get("joints"), dict):
        raise StageError("sim", "joint state file is not {version, joints}", path, "save the state again")
    lw.restore_joint_states(data["joints"])
    return True


def restore_state_file(lw: LoadedWorld, state_file: str | Path) -> None:
    """``p.restoreState(fileName=...)`` and the break-away joints saved beside it."""
    p.restoreState(fileName=str(state_file), physicsClientId=lw.client)
    load_joint_states(lw, state_file)


def update_poses(lw: LoadedWorld) -> None:
    """Write the simulated base poses back into ``lw.world`` (after settling, before saving)."""
    from pwtf.tasks.state import base_pose

    for o in lw.world.objects:
        if o.kind == "static":
            continue
        pos, quat = base_pose(lw.client, lw.bodies[o.name])
        o.pose = Pose([float(v) for v in pos], [float(v) for v in quat])
