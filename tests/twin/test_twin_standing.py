"""An object standing on a static one (a charger plugged into its power strip) rests where it was
seen: the two solids do not overlap, the static support collides as its closed mesh (not a
proud convex hull), and the stander starts just clear of it. And the true solid of an object
made of several touching boxes is their union (twin_metrics)."""

import numpy as np
import pytest
import trimesh
from heightfield_mesh import heightfield_mesh

from pwtf.segment.plane import Plane
from pwtf.segment.proposals import Candidate
from pwtf.segment.stage import Segmentation
from pwtf.twin import reconstruct as R

BASE = 0.035
"""The strip's top; the charger (4 x 3 cm, 2.4 cm tall) stands on it."""
STRIP = (0.5, 0.7, -0.03, 0.06, BASE)
CHARGER = (0.58, 0.62, 0.0, 0.03, BASE + 0.024)


def _candidate(mesh, faces, index, name, role) -> Candidate:
    verts = np.unique(mesh.faces[faces])
    p = mesh.vertices[verts]
    return Candidate(
        index, "geometry", faces, verts, p.mean(0), np.stack([p.min(0), p.max(0)]), 1.0, -1, name, role
    )


def build_and_settle(seg: Segmentation, cfg, out_dir, scene: str, name: str):
    """Build the twin of ``seg``, load it, and return ``name``'s settling at load (mm), the built
    objects and the build stats."""
    from pwtf import schemas
    from pwtf.twin.load import load

    twin, built, stats = R.build_twin(seg, None, out_dir, scene, cfg)
    schemas.save(out_dir / "twin.json", twin)
    tw = load(out_dir / "twin.json")
    try:
        return tw.settle_stats["displacement_mm"][name], built, stats
    finally:
        tw.close()


def charger_on_strip(rim: float) -> Segmentation:
    """The segmentation of a height field with the charger on the strip; the charger's walls up to
    ``rim`` above the strip's top are labelled as the strip (the split between touching objects
    gives a TSDF's fillet and the charger's lower rim to the strip)."""
    mesh = heightfield_mesh([STRIP, CHARGER], x_start=0.45)
    c = mesh.triangles_center
    near = (c[:, 0] > 0.578) & (c[:, 0] < 0.622) & (c[:, 1] > -0.002) & (c[:, 1] < 0.032)
    charger = near & (c[:, 2] > BASE + rim)
    strip = (c[:, 0] > 0.498) & (c[:, 0] < 0.702) & (c[:, 1] > -0.032) & (c[:, 1] < 0.062)
    strip &= ~charger & (c[:, 2] > 1e-3)
    labels = np.zeros(len(mesh.faces), np.int64)
    labels[charger], labels[strip] = 1, 2
    objects = [
        _candidate(mesh, np.nonzero(charger)[0], 0, "charger", "movable"),
        _candidate(mesh, np.nonzero(strip)[0], 1, "power_strip", "target"),
    ]
    vlabels = np.zeros(len(mesh.vertices), np.int64)
    for k, o in enumerate(objects):
        vlabels[o.vertices] = k + 1
    plane = Plane(np.array([0.0, 0.0, 1.0]), 0.0)
    return Segmentation(mesh, plane, objects, objects, labels, vlabels)


def test_a_charger_on_its_static_strip_settles_where_it_was_seen(tmp_path):
    """unplug_charger_s0 (TSDF of true depth): the strip's one V-HACD hull stood 2 mm proud of its
    top and the split had given the strip the charger's lower rim, so the charger started 5.6 mm
    inside the strip and was pushed up by that much at load (the default twin: 6.8 mm)."""
    seg = charger_on_strip(0.004)
    cfg = R.ReconstructConfig(static=["power_strip"], decomposition="vhacd")
    settle, built, stats = build_and_settle(seg, cfg, tmp_path, "charger_test", "charger")
    print(f"\ncharger settles {settle:.2f} mm, lift {stats['objects']['charger']['lift_m'] * 1000:.2f} mm")
    # Before: 5.1 mm, pushed out of the strip's hull (lift 0); now 0.06 mm (lift 1.3 mm).
    assert settle < 1.0, settle
    # It rests on the strip: its seen bottom within 2 mm of the strip's top.
    assert stats["objects"]["charger"]["lift_m"] < 0.002
    assert stats["objects"]["charger"]["stands_on"] == "power_strip"
    assert stats["objects"]["power_strip"]["decomposition"] == "mesh"
    # ... decimated: a charger resting in a dense concave mesh made a rollout 70x slower.
    strip_collision = trimesh.load(tmp_path / "objects" / "power_strip" / "collision.obj", force="mesh")
    assert len(strip_collision.faces) <= cfg.static_collision_faces
    strip = next(b for b in built if b.name == "power_strip")
    charger = next(b for b in built if b.name == "charger")
    # The strip's solid stops at its top under the charger (and a little around it).
    v = strip.solid.mesh.vertices
    under = (v[:, 0] > 0.578) & (v[:, 0] < 0.622) & (v[:, 1] > -0.002) & (v[:, 1] < 0.032)
    assert v[under, 2].max() < BASE + 0.0025
    assert charger.solid.mesh.bounds[0][2] == pytest.approx(BASE, abs=0.0021)


def test_the_strip_keeps_its_whole_top_without_a_stander():
    """The seat only changes the columns around a stander: the strip alone is its height field."""
    mesh = heightfield_mesh([STRIP], x_start=0.45)
    plane = Plane(np.array([0.0, 0.0, 1.0]), 0.0)
    c = mesh.triangles_center
    surface = mesh.submesh([np.nonzero(c[:, 2] > 1e-3)[0]], append=True)
    solid = R.solid_from_surface(surface, plane, 0.002, smooth=0, seat_margin=0.004)
    assert solid.volume == pytest.approx(0.2 * 0.09 * BASE, rel=0.04)


def strip_of_boxes() -> tuple[trimesh.Trimesh, float]:
    """A power strip as the synthetic scenes build it (pwtf.synth.objects_more.make_power_strip):
    a base box and four boxes around a socket recess that touch each other and the base, one
    mesh of closed, touching boxes; and its true volume."""
    lx, ly, lz, depth, hole, px = 0.26, 0.065, 0.035, 0.012, 0.015, 0.03
    floor = lz - depth
    zc, th = floor + depth / 2, depth / 2
    boxes = [
        ((0, 0, floor / 2), (lx / 2, ly / 2, floor / 2)),
        (((-lx / 2 + px - hole) / 2, 0, zc), ((px - hole + lx / 2) / 2, ly / 2, th)),
        (((lx / 2 + px + hole) / 2, 0, zc), ((lx / 2 - px - hole) / 2, ly / 2, th)),
        ((px, (ly / 2 + hole) / 2, zc), (hole, (ly / 2 - hole) / 2, th)),
        ((px, -(ly / 2 + hole) / 2, zc), (hole, (ly / 2 - hole) / 2, th)),
    ]
    parts = [
        trimesh.creation.box(2 * np.array(h), trimesh.transformations.translation_matrix(c)) for c, h in boxes
    ]
    mesh = trimesh.util.concatenate(parts)
    mesh.apply_translation([0.55, 0.05, 0.0])
    volume = lx * ly * lz - (2 * hole) ** 2 * depth
    return trimesh.Trimesh(mesh.vertices, mesh.faces), volume


def test_the_true_solid_of_touching_boxes_is_their_union():
    """twin_metrics' true volume, centroid and occupancy of the unplug_charger strip: ray parity
    over the whole mesh counted the shared faces (479 instead of 588 cm^3 on unplug_charger_s0, IoU
    0.65 for a strip twin within 1 % of the true volume); each body alone, united, is right."""
    from pwtf.twin.metrics import true_solid

    gt, volume = strip_of_boxes()
    v = 0.002
    lo, hi = gt.bounds[0] - 0.737 * v, gt.bounds[1] + v  # no voxel centre on a face
    axes = [np.arange(lo[i], hi[i], v) + v / 2 for i in range(3)]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    occ, vol, centre = true_solid(gt, pts, v)
    assert vol == pytest.approx(volume, rel=0.02)
    assert occ.sum() * v**3 == pytest.approx(volume, rel=0.06)  # 2 mm voxels: 555 cm^3 (parity: 443)
    inside = (np.abs(pts - gt.bounds.mean(0)) < np.array([0.13, 0.0325, 0.0175]) - v).all(1)
    inside &= ~((np.abs(pts[:, :2] - [0.58, 0.05]) < 0.015 + v).all(1) & (pts[:, 2] > 0.023 - v))
    assert occ[inside].all()
    assert np.linalg.norm(centre - [0.55, 0.05, 0.0172]) < 0.001


def test_disjoint_watertight_bodies_keep_their_exact_volume():
    """A charger's core and brick (1 mm apart): the exact volume and centre of mass, as for one body."""
    from pwtf.twin.metrics import true_solid

    core = trimesh.creation.box(
        [0.026, 0.026, 0.012], trimesh.transformations.translation_matrix([0, 0, 0.006])
    )
    brick = trimesh.creation.box(
        [0.038, 0.03, 0.025], trimesh.transformations.translation_matrix([0, 0, 0.0255])
    )
    gt = trimesh.util.concatenate([core, brick])
    v = 0.002
    axes = [np.arange(gt.bounds[0][i] - v, gt.bounds[1][i] + v, v) + v / 2 for i in range(3)]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    _, vol, centre = true_solid(gt, pts, v)
    assert vol == pytest.approx(core.volume + brick.volume, rel=1e-9)
    expected = (core.volume * core.center_mass + brick.volume * brick.center_mass) / (
        core.volume + brick.volume
    )
    assert np.allclose(centre, expected)


def test_a_basket_floor_left_in_the_background_does_not_kick_the_basket(tmp_path):
    """cucumber_basket_s0 (default profile): the segmentation missed the basket's low floor, which
    stayed in the background's collision mesh (faces 1-7 cm from the basket's walls, so not
    dropped as crumbs at its rim), inside the basket's hulls: the basket was thrown 258 mm at load.
    Background faces inside a movable object's hulls are not background collision."""

    rim = [
        (0.55, 0.75, -0.06, -0.05, 0.05),
        (0.55, 0.75, 0.05, 0.06, 0.05),
        (0.55, 0.56, -0.06, 0.06, 0.05),
        (0.74, 0.75, -0.06, 0.06, 0.05),
    ]
    floor = (0.5601, 0.7399, -0.0499, 0.0499, 0.006)
    mesh = heightfield_mesh([floor, *rim], x_start=0.45)
    c = mesh.triangles_center
    walls = c[:, 2] > 0.008
    labels = walls.astype(np.int64)
    basket = _candidate(mesh, np.nonzero(walls)[0], 0, "basket", "target")
    vlabels = np.zeros(len(mesh.vertices), np.int64)
    vlabels[basket.vertices] = 1
    plane = Plane(np.array([0.0, 0.0, 1.0]), 0.0)
    seg = Segmentation(mesh, plane, [basket], [basket], labels, vlabels)
    cfg = R.ReconstructConfig(decomposition="hull")
    settle, _, stats = build_and_settle(seg, cfg, tmp_path, "basket_test", "basket")
    print(
        f"\nbasket settles {settle:.2f} mm; background collision faces {stats.get('background_collision_faces', 0)}"
    )
    assert settle < 1.0, settle


def _pull_up(tw, name: str, force_n: float, steps: int = 60) -> float:
    """Pull ``name`` straight up with ``force_n`` (on top of its weight) for ``steps`` steps;
    return how far it rose (mm)."""
    import pybullet as p

    body, cid = tw.bodies[name], tw.client
    z0 = p.getBasePositionAndOrientation(body, physicsClientId=cid)[0][2]
    mass = p.getDynamicsInfo(body, -1, physicsClientId=cid)[0]
    for _ in range(steps):
        pos = p.getBasePositionAndOrientation(body, physicsClientId=cid)[0]
        p.applyExternalForce(body, -1, [0, 0, force_n + 9.81 * mass], pos, p.WORLD_FRAME, physicsClientId=cid)
        tw.lw.step()
    return (p.getBasePositionAndOrientation(body, physicsClientId=cid)[0][2] - z0) * 1000


@pytest.mark.parametrize("plugged", [False, True])
def test_a_plugged_charger_holds_until_pulled_past_its_guessed_force(tmp_path, plugged):
    """twin.build.plugs: the charger the user says is plugged in is held by a break-away joint to
    the strip (as the ground-truth twin's true plug is); without it a 5 N tug lifts it out."""
    from pwtf import schemas
    from pwtf.twin.load import load

    plugs = {"charger": R.PlugSpec(into="power_strip", break_force=20.0)} if plugged else {}
    cfg = R.ReconstructConfig(static=["power_strip"], decomposition="vhacd", plugs=plugs)
    twin, _, _ = R.build_twin(charger_on_strip(0.004), None, tmp_path, "charger_test", cfg)
    schemas.save(tmp_path / "twin.json", twin)
    charger = next(
        o for o in schemas.load(tmp_path / "twin.json", schemas.Twin).objects if o.name == "charger"
    )
    assert len(charger.breakable_joints) == int(plugged)
    # Fused with the strip where its recess was never seen: no contact between them while plugged.
    assert all(not j.collide_connected for j in charger.breakable_joints)
    tw = load(tmp_path / "twin.json")
    try:
        if not plugged:
            assert _pull_up(tw, "charger", 5.0) > 20.0
            return
        (joint,) = tw.lw.breakables.values()
        assert joint.connected and tw.settle_stats["displacement_mm"]["charger"] < 1.0
        assert _pull_up(tw, "charger", 10.0) < 1.0 and joint.connected  # half the guess: it holds
        assert _pull_up(tw, "charger", 30.0) > 20.0 and not joint.connected  # 1.5x: it comes out
    finally:
        tw.close()


def test_a_plug_into_an_unknown_object_names_the_config_key(tmp_path):
    from pwtf.io import StageError

    cfg = R.ReconstructConfig(static=["power_strip"], plugs={"charger": R.PlugSpec(into="socket")})
    with pytest.raises(StageError, match="twin.build.plugs.charger: no object 'socket'"):
        R.build_twin(charger_on_strip(0.004), None, tmp_path, "charger_test", cfg)
