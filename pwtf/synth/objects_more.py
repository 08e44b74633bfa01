"""Procedural objects for the remaining paper tasks: sponge and spill, cup and plant pot, drum,
drum stick, xylophone, power strip with plug, shoes.

Every builder returns :class:`pwtf.synth.world.Placed` items (plus a dict of dimensions the task
goal needs). Conventions follow :mod:`pwtf.synth.world`: base frame at the bottom centre of an
object resting on the table, placeholder URDF masses, per-seed physics in world.json.
"""

from __future__ import annotations

import math

import numpy as np
import trimesh

from pwtf.schemas import BreakableJoint, Physics, Pose, WorldObject
from pwtf.synth import meshes as M
from pwtf.synth.textures import make_texture
from pwtf.synth.world import AssetWriter, Placed, draw_physics

# ----------------------------------------------------------------------------- mesh helpers


def prism_mesh(xy: np.ndarray, z0: float, z1: float) -> trimesh.Trimesh:
    """A closed prism over a star-shaped polygon (counter-clockwise, star-shaped from its mean)."""
    xy = np.asarray(xy, float)
    n = len(xy)
    c = xy.mean(0)
    verts = np.vstack(
        [[c[0], c[1], z0], [c[0], c[1], z1], np.c_[xy, np.full(n, z0)], np.c_[xy, np.full(n, z1)]]
    )
    faces = []
    for i in range(n):
        j = (i + 1) % n
        b0, b1, t0, t1 = 2 + i, 2 + j, 2 + n + i, 2 + n + j
        faces += [[0, b1, b0], [1, t0, t1], [b0, b1, t1], [b0, t1, t0]]
    m = trimesh.Trimesh(verts, np.array(faces), process=True)
    m.fix_normals()
    return m


def cylinder(radius: float, height: float, z0: float = 0.0, sections: int = 32, turn: float = 0.0):
    """Upright cylinder from z0 to z0 + height; ``turn`` rotates its facets about z."""
    m = trimesh.creation.cylinder(radius=radius, height=height, sections=sections)
    if turn:
        m.apply_transform(trimesh.transformations.rotation_matrix(turn, [0, 0, 1]))
    m.apply_translation([0, 0, z0 + height / 2])
    return m


def _object(
    assets: AssetWriter,
    name: str,
    role: str,
    kind: str,
    mesh,
    tex,
    physics: Physics,
    collision=(),
    links=None,
    joints=(),
    surface=None,
    visual_only=False,
    **extra,
) -> WorldObject:
    """One textured single-link object (or ``links`` given whole)."""
    if links is None:
        obj = assets.textured_obj(name, "visual", mesh, tex)
        half = mesh.extents / 2
        links = [
            M.LinkSpec(
                name, obj, collision=list(collision), inertia=M.box_inertia(half), visual_only=visual_only
            )
        ]
    return WorldObject(
        name=name,
        role=role,
        kind=kind,
        urdf=assets.urdf(name, links, list(joints)),
        pose=Pose([0, 0, 0]),
        physics=physics,
        mesh=assets.surface(name, surface if surface is not None else mesh),
        **extra,
    )


def _soften(assets: AssetWriter, wo: WorldObject, stiffness: float, damping: float) -> None:
    """Give the object's links a compliant contact (pybullet reads <contact> in a URDF link)."""
    path = assets.root / wo.urdf
    tag = f'<contact><stiffness value="{stiffness:.6g}"/><damping value="{damping:.6g}"/></contact>'
    path.write_text(path.read_text().replace("</link>", f"    {tag}\n  </link>"))


# ----------------------------------------------------------------------------- clean up


def make_sponge(assets: AssetWriter, rng: np.random.Generator, name: str = "sponge") -> tuple[Placed, dict]:
    """A kitchen sponge: a foam block with a scrub pad on top, compliant contacts."""
    hx, hy = float(rng.uniform(0.040, 0.048)), float(rng.uniform(0.026, 0.030))
    foam, pad = float(rng.uniform(0.011, 0.014)), 0.003
    hz = foam + pad / 2
    boxes = [M.Box((0, 0, foam), (hx, hy, foam)), M.Box((0, 0, 2 * foam + pad / 2), (hx, hy, pad / 2))]
    mesh = M.boxes_mesh(boxes)
    tex = make_texture(rng, 512, base_rgb=rng.uniform([0.8, 0.65, 0.1], [0.95, 0.85, 0.3]), spread=0.25)
    coll = [M.Box((0, 0, hz), (hx, hy, hz))]
    wo = _object(
        assets,
        name,
        "movable",
        "movable",
        mesh,
        tex,
        draw_physics(rng, (0.02, 0.04), (0.8, 1.0)),
        collision=coll,
        surface=M.boxes_mesh(coll),
    )
    # Soft-ish foam: ~1 mm under its own weight's worth of squeeze per 4 N.
    _soften(assets, wo, stiffness=float(rng.uniform(3000.0, 5000.0)), damping=60.0)
    return Placed(wo, radius=math.hypot(hx, hy), z=0.0), {"half_extents": [hx, hy, hz]}


def make_spill(assets: AssetWriter, rng: np.random.Generator, name: str = "spill") -> tuple[Placed, dict]:
    """Spilled tea: a thin brown blob printed on the table (visual only, nothing to collide with)."""
    r0 = float(rng.uniform(0.045, 0.06))
    n = 48
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
    lobes = sum(
        float(rng.uniform(0.05, 0.15)) * np.cos(k * ang + float(rng.uniform(0, 2 * np.pi))) for k in (2, 3, 5)
    )
    rad = r0 * (1.0 + lobes)
    xy = np.c_[rad * np.cos(ang), rad * np.sin(ang)]
    mesh = prism_mesh(xy, 0.0, 0.0003)
    tex = make_texture(
        rng, 256, base_rgb=rng.uniform([0.45, 0.25, 0.08], [0.6, 0.35, 0.15]), spread=0.15, shapes=30
    )
    wo = _object(assets, name, "spill", "static", mesh, tex, Physics(mass=0.0), visual_only=True)
    info = {"radius": float(rad.min()), "radius_max": float(rad.max())}
    return Placed(wo, radius=float(rad.max()), z=0.0), info


# ----------------------------------------------------------------------------- water plant


def make_cup(assets: AssetWriter, rng: np.random.Generator, name: str = "cup") -> tuple[Placed, dict]:
    """An open cylindrical cup (collides as its convex hull: a closed cylinder)."""
    r, h, wall = float(rng.uniform(0.027, 0.031)), float(rng.uniform(0.085, 0.095)), 0.003
    outer = trimesh.creation.annulus(r_min=r - wall, r_max=r, height=h - wall, sections=40)
    outer.apply_translation([0, 0, wall + (h - wall) / 2])
    mesh = trimesh.util.concatenate([outer, cylinder(r, wall, sections=40)])
    tex = make_texture(rng, 512, spread=0.6, shapes=150)
    wo = _object(
        assets,
        name,
        "movable",
        "movable",
        mesh,
        tex,
        draw_physics(rng, (0.08, 0.14), (0.8, 1.0)),
        surface=cylinder(r, h, sections=40),
    )
    return Placed(wo, radius=r, z=0.0), {"radius": r, "height": h}


def make_pot(assets: AssetWriter, rng: np.random.Generator, name: str = "plant_pot") -> tuple[Placed, dict]:
    """A flower pot (tapered, soil on top) with a low leafy plant that is visual only."""
    r_top, r_bot = float(rng.uniform(0.06, 0.07)), float(rng.uniform(0.045, 0.05))
    h = float(rng.uniform(0.07, 0.09))
    pot = trimesh.creation.cylinder(radius=1.0, height=h, sections=40)
    v = pot.vertices.copy()
    v[:, :2] *= np.where(v[:, 2:3] > 0, r_top, r_bot)
    v[:, 2] += h / 2
    pot = trimesh.Trimesh(v, pot.faces)
    pot_tex = make_texture(rng, 512, base_rgb=rng.uniform([0.6, 0.3, 0.15], [0.75, 0.4, 0.25]), spread=0.3)
    pot_obj = assets.textured_obj(name, "visual", pot, pot_tex)
    leaves = []
    for k in range(int(rng.integers(5, 8))):
        a = 2 * np.pi * k / 7 + float(rng.uniform(-0.3, 0.3))
        leaf = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        leaf.vertices *= [0.035, 0.012, 0.006]
        tilt = trimesh.transformations.rotation_matrix(-0.5, [0, 1, 0])
        leaf.apply_transform(tilt)
        leaf.apply_translation([0.025, 0, 0])
        leaf.apply_transform(trimesh.transformations.rotation_matrix(a, [0, 0, 1]))
        leaves.append(leaf)
    plant = trimesh.util.concatenate(leaves + [cylinder(0.004, 0.02, 0.0, 12)])
    plant.apply_translation([0, 0, h])
    plant_tex = make_texture(rng, 256, base_rgb=rng.uniform([0.1, 0.4, 0.1], [0.2, 0.6, 0.2]), spread=0.2)
    plant_obj = assets.textured_obj(name, "plant", plant, plant_tex)
    links = [
        M.LinkSpec("pot", pot_obj, inertia=M.box_inertia((r_top, r_top, h / 2))),
        M.LinkSpec("plant", plant_obj, mass=0.01, inertia=(1e-6, 1e-6, 1e-6), visual_only=True),
    ]
    joints = [M.JointSpec("plant_joint", "fixed", "pot", "plant", (0, 0, 0))]
    wo = _object(
        assets,
        name,
        "container",
        "movable",
        pot,
        None,
        draw_physics(rng, (0.8, 1.2), (0.8, 1.0)),
        links=links,
        joints=joints,
        surface=pot,
    )
    return Placed(wo, radius=r_top, z=0.0), {"rim_radius": r_top, "rim_z": h}


# ----------------------------------------------------------------------------- drum, stick, xylophone


def make_stick(
    assets: AssetWriter, rng: np.random.Generator, name: str = "drum_stick"
) -> tuple[Placed, dict]:
    """A mallet along x: an octagonal handle (flats up and to the sides) and a ball head at +x."""
    length = float(rng.uniform(0.24, 0.26))
    r_h, r_b = 0.012, float(rng.uniform(0.017, 0.019))
    handle = cylinder(r_h, length - r_b, -(length - r_b) / 2, sections=8, turn=math.pi / 8)
    handle.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, [0, 1, 0]))
    handle.apply_translation([-r_b / 2, 0, 0])
    head = trimesh.creation.icosphere(subdivisions=2, radius=r_b)
    head.apply_translation([length / 2 - r_b, 0, 0])
    mesh = trimesh.util.concatenate([handle, head])
    # Base frame: the handle's axis at the middle; the handle rests flat on the table.
    z = r_h * math.cos(math.pi / 8)  # the octagon's apothem
    tex = make_texture(rng, 512, base_rgb=rng.uniform([0.55, 0.4, 0.2], [0.75, 0.55, 0.35]), spread=0.3)
    wo = _object(
        assets,
        name,
        "tool",
        "movable",
        mesh,
        tex,
        draw_physics(rng, (0.05, 0.08), (0.8, 1.0)),
        surface=trimesh.convex.convex_hull(mesh),
    )
    info = {
        "head_offset": [length / 2 - r_b, 0.0, 0.0],
        "head_radius": r_b,
        "grasp_offset": [-length / 2 + 0.08, 0.0, 0.0],
        "handle_half_height": z,
        "length": length,
    }
    return Placed(wo, radius=length / 2, z=max(z, r_b)), info


def rest_stick(stick: Placed, info: dict) -> None:
    """After :func:`pwtf.synth.world.place`: pitch the stick so the head and the handle's end both
    rest on the table (the head is thicker than the handle), 1 mm above it."""
    import pybullet as p

    a, r_b, L = info["handle_half_height"], info["head_radius"], info["length"]
    x_h = info["head_offset"][0]
    theta = math.atan2(r_b - a, x_h + L / 2)
    pitch = p.getQuaternionFromAxisAngle([0, 1, 0], -theta)
    quat = p.multiplyTransforms([0, 0, 0], stick.obj.pose.quaternion, [0, 0, 0], pitch)[1]
    R = np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3)
    tail = R @ [-L / 2, 0.0, -a]
    head = R @ [x_h, 0.0, 0.0] - [0.0, 0.0, r_b]
    z = 0.001 - min(tail[2], head[2])
    x, y, _ = stick.obj.pose.position
    stick.obj.pose = Pose([x, y, float(z)], [float(v) for v in quat])


def make_drum(assets: AssetWriter, rng: np.random.Generator, name: str = "drum") -> tuple[Placed, dict]:
    """A snare-like drum: shell, a light membrane on top and a rim ring (static)."""
    r, h = float(rng.uniform(0.075, 0.09)), float(rng.uniform(0.08, 0.10))
    shell = cylinder(r, h - 0.002, sections=48)
    membrane = cylinder(r - 0.004, 0.002, h - 0.002, sections=48)
    rim = trimesh.creation.annulus(r_min=r - 0.004, r_max=r + 0.003, height=0.008, sections=48)
    rim.apply_translation([0, 0, h - 0.004])
    shell_tex = make_texture(rng, 512, base_rgb=rng.uniform([0.5, 0.05, 0.05], [0.8, 0.2, 0.2]), spread=0.3)
    mem_tex = make_texture(rng, 512, base_rgb=[0.9, 0.88, 0.82], spread=0.08, shapes=40)
    body = trimesh.util.concatenate([shell, rim])
    body_obj = assets.textured_obj(name, "visual", body, shell_tex)
    mem_obj = assets.textured_obj(name, "membrane", membrane, mem_tex)
    coll = cylinder(r, h, sections=48)
    links = [
        M.LinkSpec("shell", body_obj, inertia=M.box_inertia((r, r, h / 2))),
        M.LinkSpec("membrane", mem_obj, mass=0.01, inertia=(1e-6, 1e-6, 1e-6)),
    ]
    joints = [M.JointSpec("membrane_joint", "fixed", "shell", "membrane", (0, 0, 0))]
    wo = WorldObject(
        name=name,
        role="drum",
        kind="static",
        urdf=assets.urdf(name, links, joints),
        pose=Pose([0, 0, 0]),
        physics=Physics(mass=0.0, lateral_friction=0.6),
        mesh=assets.surface(name, coll),
        links={"membrane": "membrane"},
    )
    return Placed(wo, radius=r + 0.003, z=0.0), {"membrane_radius": r - 0.004, "membrane_z": h}


RAINBOW = [
    (0.85, 0.15, 0.15),
    (0.9, 0.5, 0.1),
    (0.9, 0.85, 0.15),
    (0.25, 0.7, 0.25),
    (0.15, 0.55, 0.85),
    (0.3, 0.25, 0.75),
    (0.6, 0.25, 0.7),
    (0.85, 0.4, 0.6),
]


def make_xylophone(
    assets: AssetWriter, rng: np.random.Generator, name: str = "xylophone"
) -> tuple[Placed, list[WorldObject], dict]:
    """A stepped wooden base (static) and bars of graded length, each bar its own static body.

    Bars lie along the base's y axis, side by side along x; bar 0 (the longest, lowest pitch) is
    at -x or +x by the seed. Bar poses are relative to the base: see :func:`place_bars`.
    """
    n = int(rng.integers(5, 8))
    width, gap, thick = 0.028, 0.006, 0.012
    longest = float(rng.uniform(0.15, 0.17))
    shortest = float(rng.uniform(0.085, 0.095))
    lengths = np.linspace(longest, shortest, n)
    side = 1.0 if rng.random() < 0.5 else -1.0
    pitch = width + gap
    xs = side * (np.arange(n) - (n - 1) / 2) * -pitch  # bar 0 at x = -side * ...
    base_h = 0.03
    slots = [
        M.Box((float(x), 0.0, base_h / 2), (pitch / 2, 0.4 * float(L), base_h / 2))
        for x, L in zip(xs, lengths)
    ]
    base_mesh = M.boxes_mesh(slots)
    tex = make_texture(rng, 512, base_rgb=rng.uniform([0.45, 0.3, 0.15], [0.6, 0.42, 0.25]), spread=0.3)
    base = _object(
        assets,
        name,
        "instrument",
        "static",
        base_mesh,
        tex,
        Physics(mass=0.0, lateral_friction=0.6),
        collision=slots,
    )
    bars, specs = [], []
    for k, (x, L) in enumerate(zip(xs, lengths)):
        bname = f"{name}_bar_{k}"
        half = (width / 2, float(L) / 2, thick / 2)
        box = M.Box((0, 0, 0), half)
        bmesh = M.boxes_mesh([box])
        btex = make_texture(rng, 256, base_rgb=RAINBOW[k % len(RAINBOW)], spread=0.12, shapes=40)
        bars.append(
            _object(
                assets,
                bname,
                "instrument_bar",
                "static",
                bmesh,
                btex,
                Physics(mass=0.0, lateral_friction=0.6),
                collision=[box],
            )
        )
        specs.append({"name": bname, "length": float(L), "offset": [float(x), 0.0, base_h + thick / 2]})
    radius = math.hypot(n * pitch / 2, longest / 2)
    info = {"bars": specs, "bar_half_width": width / 2, "bar_half_thickness": thick / 2}
    return Placed(base, radius=radius, z=0.0), bars, info


def place_bars(base: WorldObject, bars: list[WorldObject], info: dict) -> None:
    """Set each bar's pose from the base's (after the base has been placed)."""
    import pybullet as p

    pos, quat = base.pose.position, base.pose.quaternion
    for bar, spec in zip(bars, info["bars"]):
        q = p.multiplyTransforms(pos, quat, spec["offset"], [0, 0, 0, 1])
        bar.pose = Pose([float(v) for v in q[0]], [float(v) for v in q[1]])


# ----------------------------------------------------------------------------- unplug charger


PLUG_BREAK_FORCE = 15.0
"""Pull (N) out of the socket at which the charger comes out. ~25x the charger's weight (0.04-0.07
kg), so neither gravity nor a finger brushing it unseats it, and well under what a Franka grasp
holds: the fingertips' friction (2.0 x the charger's 0.7-0.9) under a force-stopped 20 N grasp holds
~2 x 20 x 1.4 = 56 N, and the score stage grasps with the planner's force (40 N by default), twice that.
Wall sockets need roughly 10-40 N to withdraw a plug."""

SEAT_GAP = 0.0005
"""The plugged-in charger's core floats this far above the recess floor (held by its joint, not
resting on the strip, so the joint carries the charger's whole weight and no contact fights it)."""


def make_power_strip(
    assets: AssetWriter, rng: np.random.Generator, name: str = "power_strip", plug_name: str = "charger"
) -> tuple[Placed, Placed, dict]:
    """A power strip (static) with a socket recess, and a charger plugged into it (movable).

    The charger's core sits in the recess (2 mm clearance a side, :data:`SEAT_GAP` above its
    floor) and is held there by a :class:`pwtf.schemas.BreakableJoint` to the strip that gives
    way when pulled out with more than :data:`PLUG_BREAK_FORCE` (see
    :mod:`pwtf.tasks.unplug_charger`); ``info["seat"]`` is the charger's pose in the strip frame.
    """
    lx, ly, lz = float(rng.uniform(0.24, 0.28)), float(rng.uniform(0.06, 0.07)), 0.035
    n, depth, hole = 4, 0.012, 0.015
    pitch = (lx - 0.04) / n
    sockets = [-lx / 2 + 0.02 + (k + 0.5) * pitch for k in range(n)]
    k = int(rng.integers(0, n))
    px = sockets[k]
    floor = lz - depth
    top_h = depth / 2
    zc = floor + top_h
    body = [
        M.Box((0, 0, floor / 2), (lx / 2, ly / 2, floor / 2)),
        M.Box(((-lx / 2 + px - hole) / 2, 0, zc), ((px - hole + lx / 2) / 2, ly / 2, top_h)),
        M.Box(((lx / 2 + px + hole) / 2, 0, zc), ((lx / 2 - px - hole) / 2, ly / 2, top_h)),
        M.Box((px, (ly / 2 + hole) / 2, zc), (hole, (ly / 2 - hole) / 2, top_h)),
        M.Box((px, -(ly / 2 + hole) / 2, zc), (hole, (ly / 2 - hole) / 2, top_h)),
    ]
    marks = [M.Box((x, 0, lz + 0.0005), (0.012, 0.012, 0.0005)) for j, x in enumerate(sockets) if j != k]
    mesh = M.boxes_mesh(body + marks)
    tex = make_texture(rng, 512, base_rgb=rng.uniform(0.8, 0.95, 3), spread=0.15, shapes=60)
    strip = _object(
        assets,
        name,
        "power_strip",
        "static",
        mesh,
        tex,
        Physics(mass=0.0, lateral_friction=0.8),
        collision=body,
    )
    core = M.Box((0, 0, depth / 2), (hole - 0.002, hole - 0.002, depth / 2))
    ch = float(rng.uniform(0.022, 0.028))
    brick = M.Box((0, 0, depth + 0.001 + ch / 2), (0.019, 0.015, ch / 2))
    cable = M.Box((0, 0.015 + 0.02, depth + 0.001 + ch * 0.4), (0.004, 0.02, 0.004))
    plug_mesh = M.boxes_mesh([core, brick, cable])
    plug_tex = make_texture(rng, 512, base_rgb=rng.uniform(0.05, 0.3, 3), spread=0.25, shapes=80)
    plug = _object(
        assets,
        plug_name,
        "movable",
        "movable",
        plug_mesh,
        plug_tex,
        draw_physics(rng, (0.04, 0.07), (0.7, 0.9)),
        collision=[core, brick],
        surface=M.boxes_mesh([core, brick]),
    )
    plug.breakable_joints = [
        BreakableJoint(
            name="socket",
            parent=name,
            pose=Pose([px, 0.0, floor + SEAT_GAP]),
            break_force=PLUG_BREAK_FORCE,
            axis=[0.0, 0.0, 1.0],
        )
    ]
    info = {
        "seat": [px, 0.0, floor + SEAT_GAP],
        "socket_offset": [px, 0.0, floor],
        "socket_depth": depth,
        "grip_height": depth + 0.001 + ch / 2,
        "plug_half_width": 0.015,
    }
    strip_placed = Placed(strip, radius=math.hypot(lx, ly) / 2 + 0.02, z=0.0, yaw_range=(-0.6, 0.6))
    return strip_placed, Placed(plug, radius=0.03, z=0.0), info


# ----------------------------------------------------------------------------- shoes


def shoe_outline(length: float, width: float, right: bool, n: int = 40) -> np.ndarray:
    """A sole outline along +x (toe at +x), counter-clockwise; the big-toe bulge on the inner side.

    A left shoe's inner side is its right (-y); a right shoe is its mirror image.
    """
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    x = 0.5 * length * np.cos(t)
    # Wider at the ball of the foot, narrower at the heel.
    w = 0.5 * width * (0.78 + 0.22 * np.cos(t)) * np.sin(t)
    # Inner side straighter and the toe box pushed inwards: asymmetric left/right.
    inner = np.sin(t) < 0
    toe = np.clip(np.cos(t), 0, None) ** 2
    y = np.where(inner, w * (0.85 + 0.25 * toe), w * (1.0 - 0.25 * toe))
    y = y - 0.12 * width * toe
    xy = np.c_[x, y]
    if right:
        xy = np.c_[x, -y][::-1]
    return xy


def make_shoe(
    assets: AssetWriter, rng: np.random.Generator, name: str, length: float, width: float, right: bool, rgb
) -> Placed:
    """A shoe: a sole prism and a lower upper prism set back from the toe (collides as its hull)."""
    sole = shoe_outline(length, width, right)
    upper = shoe_outline(length * 0.8, width * 0.92, right) - [0.1 * length, 0.0]
    mesh = trimesh.util.concatenate([prism_mesh(sole, 0.0, 0.012), prism_mesh(upper, 0.012, 0.045)])
    tex = make_texture(rng, 512, base_rgb=rgb, spread=0.2, shapes=120)
    wo = _object(
        assets,
        name,
        "shoe",
        "movable",
        mesh,
        tex,
        draw_physics(rng, (0.15, 0.25), (0.7, 0.9)),
        surface=trimesh.convex.convex_hull(mesh),
    )
    return Placed(wo, radius=length / 2, z=0.0)
