"""What a user tells pwtf about a synthetic scene's objects: conf/objects/<scene>.yaml.

Each file names the task's objects (``segment.movable``, ``segment.targets``; the task roles,
one table per task below), says which of them stay put (``twin.build.static``) and gives one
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

HEADER = """# @package _global_
# What the user says about {scene}'s objects (pwtf/segment/scene_objects.py): the task's
# objects by name, which stay put, and one click on each (a table-frame point, metres) that
# names the nearest segmented candidate when the naming critic declines. Written from the
# synthetic layout by `python -m pwtf.segment.scene_objects` (a stand-in for a user's clicks).
"""


def scene_objects(task: str, seed: int, distractors: int = 0) -> dict:
    """The conf/objects entry of one synthetic scene (generates its layout in a temp folder)."""
    from pwtf.segment.naming import oracle_points
    from pwtf.synth.scene import SceneConfig, generate_world

    movable, targets, static = TASK_OBJECTS[task]
    with tempfile.TemporaryDirectory() as td:
        generate_world(SceneConfig(task=task, seed=seed, distractors=distractors), Path(td))
        points = oracle_points(Path(td) / "world.json")
    clicks = {n: [round(float(x), 4) for x in points[n]] for n in movable + targets}
    out = {"segment": {"movable": movable, "targets": targets, "points": clicks}}
    if static:
        out["twin"] = {"build": {"static": static}}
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
