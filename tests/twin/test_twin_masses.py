"""Masses are volume x a user-supplied density (material or number per object), never the true
mass; with the materials conf/objects gives, every task's movable objects weigh about right."""

from pathlib import Path

import numpy as np
import pytest

from pwtf import schemas
from pwtf.io import StageError
from pwtf.twin import reconstruct as R
from pwtf.twin.export_gt import GtTwinConfig, estimate_mass, mesh_volume, visual_volumes
from pwtf.twin.materials import MATERIALS, density_of, estimated_mass


def test_density_comes_from_the_users_density_then_material_then_default():
    assert density_of("sponge", 900.0, {"sponge": "foam"}, {}) == (MATERIALS["foam"], "material foam")
    assert density_of("sponge", 900.0, {"sponge": "foam"}, {"sponge": 120.0}) == (120.0, "densities")
    assert density_of("cup", 900.0, {"sponge": "foam"}, {}) == (900.0, "default")
    with pytest.raises(ValueError, match="unknown material 'styrofoam'.*foam"):
        density_of("sponge", 900.0, {"sponge": "styrofoam"}, {})
    with pytest.raises(ValueError, match="unknown material"):
        R.ReconstructConfig(materials={"sponge": "styrofoam"}).validate()


def test_ground_truth_twin_mass_uses_the_material(cucumber_twin):
    world_json, _ = cucumber_twin
    world = schemas.load(world_json, schemas.World)
    cucumber = next(o for o in world.objects if o.name == "cucumber")
    cfg = GtTwinConfig(materials={"cucumber": "vegetable"})
    volume = visual_volumes(Path(world_json).parent, cucumber, cfg.volume_voxel_m)[0]
    assert estimate_mass(cucumber, Path(world_json).parent, cfg) == pytest.approx(
        volume * MATERIALS["vegetable"]
    )
    with pytest.raises(StageError, match="unknown material"):
        estimate_mass(cucumber, Path(world_json).parent, GtTwinConfig(materials={"cucumber": "veg"}))


def _textured_object(tmp_path, name: str, role: str, mesh, surface):
    """A movable synthetic object with a random texture and the world ``surface`` mesh given."""
    from pwtf.schemas import Physics
    from pwtf.synth.objects_more import _object
    from pwtf.synth.textures import make_texture
    from pwtf.synth.world import AssetWriter

    tex = make_texture(np.random.default_rng(0), 64)
    return _object(
        AssetWriter(tmp_path), name, role, "movable", mesh, tex, Physics(mass=0.1), surface=surface
    )


def _mallet(tmp_path, pitch: float = 0.3):
    """A textured mallet (a handle bar, a head cube over its end, box UVs: the OBJ splits at its
    seams) whose world ``mesh`` is its convex hull, as the synthetic drum stick's; pitched.
    (world dir, object, true volume m^3)."""
    import math

    import trimesh

    from pwtf.schemas import Pose
    from pwtf.synth import meshes as M

    handle, head = M.Box((0.0, 0, 0), (0.1, 0.01, 0.01)), M.Box((0.1, 0, 0), (0.02, 0.02, 0.02))
    mesh = M.boxes_mesh([handle, head])
    o = _textured_object(tmp_path, "mallet", "tool", mesh, surface=trimesh.convex.convex_hull(mesh))
    o.pose = Pose([0.4, 0.0, 0.05], [0.0, math.sin(pitch / 2), 0.0, math.cos(pitch / 2)])
    overlap = 0.02 * 0.02 * 0.02  # the head's inner half over the handle's end
    return tmp_path, o, 0.2 * 0.02 * 0.02 + 0.04**3 - overlap


def test_ground_truth_twin_mass_is_the_visual_solid_not_the_collision_hull(tmp_path):
    """The drum stick's mass came from its convex hull (the surface the synthetic world collides
    with): +51 % of its visual solid on lowest_tune_s0, so the twin's stick weighed 0.084 kg
    against a true 0.064 and sat millimetres off in the hand. A reconstruction closes what the scan
    sees; the ground-truth twin closes the true visual meshes, overlapping bodies counted once."""
    world_dir, o, volume = _mallet(tmp_path)
    hull = mesh_volume(world_dir / o.mesh)
    assert hull > 1.5 * volume  # the fixture is a case the hull gets wrong
    cfg = GtTwinConfig(materials={"mallet": "wood"})
    assert estimate_mass(o, world_dir, cfg) == pytest.approx(volume * MATERIALS["wood"], rel=0.02)


def test_enclosed_volume_materials_take_the_convex_hull_in_both_twins(tmp_path):
    """hollow_container is a cup's density over its enclosed volume: the solid's convex hull in the
    reconstruction and in the ground-truth twin alike (an open cup's walls are a fifth of it)."""
    import trimesh

    from pwtf.schemas import Pose
    from pwtf.synth.objects_more import cylinder

    r, h, wall = 0.03, 0.09, 0.003
    walls = trimesh.creation.annulus(r_min=r - wall, r_max=r, height=h - wall, sections=40)
    walls.apply_translation([0, 0, wall + (h - wall) / 2])
    mesh = trimesh.util.concatenate([walls, cylinder(r, wall, sections=40)])
    cup = _textured_object(tmp_path, "cup", "movable", mesh, surface=cylinder(r, h, sections=40))
    # as the synthetic cup: its world surface closed at the rim
    cup.pose = Pose([0.4, 0.0, 0.0])
    enclosed = trimesh.convex.convex_hull(mesh).volume
    gt = estimate_mass(cup, tmp_path, GtTwinConfig(materials={"cup": "hollow_container"}))
    assert gt == pytest.approx(enclosed * MATERIALS["hollow_container"], rel=1e-4)
    solid = mesh.volume  # the walls and the floor, disjoint closed bodies
    assert solid < 0.3 * enclosed
    glass = estimate_mass(cup, tmp_path, GtTwinConfig(materials={"cup": "ceramic"}))
    assert glass == pytest.approx(solid * MATERIALS["ceramic"], rel=0.02)
    # The reconstruction calls the same rule; a number in densities is over the solid.
    assert estimated_mass(
        "cup", solid, enclosed, 900.0, {"cup": "hollow_container"}, {}, 0.01
    ) == pytest.approx(enclosed * 450.0)
    assert estimated_mass(
        "cup", solid, enclosed, 900.0, {"cup": "hollow_container"}, {"cup": 450.0}, 0.01
    ) == (pytest.approx(solid * 450.0))
    assert estimated_mass("cup", 1e-7, 1e-7, 900.0, {}, {}, 0.01) == 0.01


TASKS = [
    "clean_up",
    "cucumber_basket",
    "lowest_tune",
    "pair_shoes",
    "play_drum",
    "unplug_charger",
    "water_plant",
]


@pytest.mark.slow
@pytest.mark.parametrize("task", TASKS)
def test_movable_masses_within_a_third_of_the_truth(task, tmp_path):
    """Seed 0, true geometry x the conf/objects materials (the ground-truth twin's estimate)
    against the world's true masses. Seen: 0.75-1.02 x from the visual solids (0.75-1.31 x from
    the collision hulls, the drum stick 1.31; 0.47-4.1 x with 900 kg/m^3 for all)."""
    from pwtf.segment.scene_objects import TASK_MATERIALS, TASK_OBJECTS
    from pwtf.synth.scene import SceneConfig, generate_world

    generate_world(SceneConfig(task=task, seed=0), tmp_path)
    world = schemas.load(tmp_path / "world.json", schemas.World)
    cfg = GtTwinConfig(materials=TASK_MATERIALS.get(task, {}))
    for o in world.objects:
        if o.name in TASK_OBJECTS[task][0]:
            ratio = estimate_mass(o, tmp_path, cfg) / o.physics.mass
            print(f"{task} {o.name}: {ratio:.2f} x true")
            assert 0.66 < ratio < 1.5, (o.name, ratio)
