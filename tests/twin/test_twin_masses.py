"""Masses are volume x a user-supplied density (material or number per object), never the true
mass; with the materials conf/objects gives, every task's movable objects weigh about right."""

from pathlib import Path

import pytest

from pwtf import schemas
from pwtf.io import StageError
from pwtf.twin import reconstruct as R
from pwtf.twin.export_gt import GtTwinConfig, estimate_mass, mesh_volume
from pwtf.twin.materials import MATERIALS, density_of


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
    volume = mesh_volume(Path(world_json).parent / cucumber.mesh)
    cfg = GtTwinConfig(materials={"cucumber": "vegetable"})
    assert estimate_mass(cucumber, Path(world_json).parent, cfg) == pytest.approx(
        volume * MATERIALS["vegetable"]
    )
    with pytest.raises(StageError, match="unknown material"):
        estimate_mass(cucumber, Path(world_json).parent, GtTwinConfig(materials={"cucumber": "veg"}))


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
    against the world's true masses. Seen: 0.75-1.31 x (was 0.47-4.1 x with 900 kg/m^3 for all)."""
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
