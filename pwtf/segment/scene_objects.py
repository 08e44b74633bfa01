"""What a user tells pwtf about a synthetic scene's objects: conf/objects/<scene>.yaml.

Each file names the task's objects (``segment.movable``, ``segment.targets``; the task roles,
one table per task below), says which of them stay put (``twin.build.static``), which parts of
them move on a joint (``twin.build.joints``: a click on the part, its size, travel and spring; the
twin cuts it out as a jointed link), what the movable
ones are made of (``twin.build.materials`` and ``twin.gt.materials``: their masses are volume x
that material's density, :mod:`pwtf.twin.materials`) and gives one
**click** per object (``segment.points``: a 3-D point in the table frame on or near it), which
names the candidate nearest to it whenever the naming critic declines (the default ``oracle``
critic always does; an ``openai`` VLM picks from numbered crops instead).

For the synthetic scenes the clicks were written once by this authoring tool from each scene's
generated layout (the centre of each object's bounding box): they stand in for a user clicking
on the object, and they are plain config, so the stages still read no ground truth. A user's own
capture writes the same keys by hand (or ``segment.pixels``: a click in a keyframe).

    python -m pwtf.segment.scene_objects [conf_dir]      # regenerate conf/objects/*.yaml
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import yaml

# task -> (movable, targets, static). Names are the task's object names (as in its world.json).
TASK_OBJECTS: dict[str, tuple[list[str], list[str], list[str]]] = {
    "cucumber_basket": (["cucumber"], ["basket"], []),
    "press_spacebar": ([], ["keyboard"], ["keyboard"]),
    "clean_up": (["sponge"], ["spill"], []),
    "water_plant": (["cup"], ["plant_pot"], []),
    "play_drum": (["drum_stick"], ["drum"], ["drum"]),
    "lowest_tune": (["drum_stick"], ["xylophone"], ["xylophone"]),
    "unplug_charger": (["charger"], ["power_strip"], ["power_strip"]),
    "pair_shoes": (["shoe_0_left", "shoe_0_right", "shoe_1_left", "shoe_1_right"], [], []),
}

# task -> {object: material} (pwtf.twin.materials.MATERIALS): what a user would say each movable
# object is made of; the twins' masses are volume x that material's density. Unnamed: the default.
TASK_MATERIALS: dict[str, dict[str, str]] = {
    "cucumber_basket": {"cucumber": "vegetable", "basket": "plastic"},
    "clean_up": {"sponge": "foam"},
    "water_plant": {"cup": "hollow_container", "plant_pot": "soil"},
    "play_drum": {"drum_stick": "wood"},
    "lowest_tune": {"drum_stick": "wood"},
    "unplug_charger": {"charger": "electronics"},
}

# task -> {joint name: what the user says about a moving part of a static target}: a click on it
# (written from the layout, like the object clicks), its size, travel and a round spring guess
# (not the seed's true stiffness). pwtf.twin.reconstruct.JointRegion; the twin cuts it out.
TASK_JOINTS: dict[str, dict[str, dict]] = {
    "press_spacebar": {
        "spacebar_joint": {
            "object": "keyboard",
            "link": "spacebar",
            "size": [0.1, 0.018],
            "thickness": 0.008,
            "type": "prismatic",
            "lower": -0.004,
            "upper": 0.0,
            "stiffness": 200.0,
            "damping": 1.0,
            "rest": 0.002,
        }
    },
}

HEADER = """# @package _global_
# What the user says about {scene}'s objects (pwtf/segment/scene_objects.py): the task's
# objects by name, which stay put, what they are made of, which parts move on a joint, and one
# click on each (a table-frame point, metres) that names the nearest segmented candidate when the
# naming critic declines. Written from the synthetic layout by
# `python -m pwtf.segment.scene_objects` (a stand-in for a user's clicks).
"""


def scene_objects(task: str, seed: int, distractors: int = 0) -> dict:
    """The conf/objects entry of one synthetic scene (generates its layout in a temp folder)."""
    from pwtf.segment.naming import oracle_points
    from pwtf.synth.scene import SceneConfig, generate_world

    movable, targets, static = TASK_OBJECTS[task]
    with tempfile.TemporaryDirectory() as td:
        generate_world(SceneConfig(task=task, seed=seed, distractors=distractors), Path(td))
        points = oracle_points(Path(td) / "world.json")
        joints = _joint_clicks(task, Path(td) / "world.json")
    clicks = {n: [round(float(x), 4) for x in points[n]] for n in movable + targets}
    out = {"segment": {"movable": movable, "targets": targets, "points": clicks}}
    build: dict = {}
    if static:
        build["static"] = static
    materials = TASK_MATERIALS.get(task, {})
    if materials:
        build["materials"] = dict(materials)
    if joints:
        build["joints"] = joints
    if build:
        out["twin"] = {"build": build}
    if materials:  # the ground-truth twin guesses masses the same way
        out["twin"]["gt"] = {"materials": dict(materials)}
    return out


def _joint_clicks(task: str, world_json: Path) -> dict:
    """TASK_JOINTS of ``task`` with each part's click: the top centre of the part in the generated
    layout (the press_spacebar goal's ``spacebar_offset`` on the keyboard's pose)."""
    import numpy as np
    import pybullet as p

    from pwtf import schemas

    if task not in TASK_JOINTS:
        return {}
    world = schemas.load(world_json, schemas.World)
    out = {}
    for name, spec in TASK_JOINTS[task].items():
        o = next(o for o in world.objects if o.name == spec["object"])
        R = np.array(p.getMatrixFromQuaternion(o.pose.quaternion)).reshape(3, 3)
        top = np.asarray(o.pose.position) + R @ np.asarray(world.goal["spacebar_offset"])
        out[name] = {
            "object": spec["object"],
            "link": spec["link"],
            "point": [round(float(x), 4) for x in top],
        }
        out[name].update({k: v for k, v in spec.items() if k not in out[name]})
    return out


def write_all(conf_dir: Path) -> list[Path]:
    written = []
    for path in sorted((conf_dir / "scene").glob("*.yaml")):
        scene = yaml.safe_load(path.read_text())
        if scene.get("kind", "synthetic") != "synthetic" or scene.get("task") not in TASK_OBJECTS:
            continue
        data = scene_objects(scene["task"], int(scene.get("seed", 0)), int(scene.get("distractors", 0)))
        out = conf_dir / "objects" / path.name
        out.parent.mkdir(exist_ok=True)
        out.write_text(HEADER.format(scene=path.stem) + yaml.safe_dump(data, sort_keys=False))
        written.append(out)
    return written


if __name__ == "__main__":
    from pwtf.config import CONF_DIR

    conf = Path(sys.argv[1]) if len(sys.argv) > 1 else CONF_DIR
    for p in write_all(conf):
        print(p)
