"""What a user tells pwtf about a synthetic scene's objects: conf/objects/<scene>.yaml.

Each file names the task's objects (``segment.movable``, ``segment.targets``; the task roles,
one table per task below), says which of them stay put (``twin.build.static``), which parts of
them move on a joint (``twin.build.joints``: a click on the part, its size, travel and spring; the
twin cuts it out as a jointed link), which named parts of a static object are bodies of their own
(``twin.build.parts``: the bars of a xylophone, a click, size and thickness each; the twin cuts
each out as a static body of that name, so contacts are per bar), what the movable
ones are made of (``twin.build.materials`` and ``twin.gt.materials``: their masses are volume x
that material's density, :mod:`pwtf.twin.materials`), which movable ones are plugged into
another (``twin.build.plugs``: the twin holds them by a break-away joint) and gives one
**click** per object (``segment.points``: a 3-D point in the table frame on or near it), which
names the candidate nearest to it whenever the naming critic declines (the default ``oracle``
critic always does; an ``openai`` VLM picks from numbered crops instead).

For the synthetic scenes the clicks were written once by this authoring tool from each scene's
generated layout (the centre of each object's bounding box): they stand in for a user clicking
on the object, and they are plain config, so the stages still read no ground truth. A user's own
capture writes the same keys by hand (or ``segment.pixels``: a click in a keyframe).

**One set of clicks per layout.** A synthetic layout depends on the chessboard the scan films
(its squares set the board's keep-out area on the table): the ``ci`` profile's 5 cm board
(``scan.board_square_m``) moves the objects of 16 of the 32 ``_s1``..``_s4`` scenes by up to 34 cm
from the default 4 cm board's layout. So each file holds the clicks of every layout a profile in
conf/profile makes (``segment.layouts``, keyed ``board<scene.board.square_m>_scan<scan.board_square_m>``),
and ``segment.points`` / ``twin.build.joints.*.point`` are interpolations that pick the entry of
the composed config's boards (``segment.layout``). A profile or override with a board no entry
was written for fails at composition, naming the missing key: regenerate with this tool.
Parts (``twin.build.parts.<name>``) take their click and direction (``point``, ``yaw_deg``) from
``segment.layouts.<key>.parts.<name>`` the same way; their size and thickness, which no layout
changes, are written once (what a user measures on the object; here read from the generated one).

    python -m pwtf.segment.scene_objects [conf_dir [scene ...]]   # regenerate conf/objects/*.yaml
"""

from __future__ import annotations

import math
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

import yaml
from tqdm import tqdm

from pwtf.io import write_text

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

# task -> {movable object: what the user says it is plugged into} (pwtf.twin.reconstruct.PlugSpec):
# the twin holds it there by a break-away joint at the reconstruction's guess of the pull (not the
# world's true hold).
TASK_PLUGS: dict[str, dict[str, dict]] = {
    "unplug_charger": {"charger": {"into": "power_strip"}},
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

# task -> (the static object, a function world -> [(part name, its top centre, the yaw of its
# length in degrees, [length, width], thickness)]): the named parts of a static target that are
# bodies of their own in the twin (pwtf.twin.reconstruct.PartRegion), named as the task's goal
# names them (the ground truth's separate bodies). A user clicks each part and measures it.
TASK_PARTS: dict[str, tuple[str, Callable]] = {}

HEADER = """# @package _global_
# What the user says about {scene}'s objects (pwtf/segment/scene_objects.py): the task's
# objects by name, which stay put, what they are made of, which parts move on a joint, and one
# click on each (a table-frame point, metres) that names the nearest segmented candidate when the
# naming critic declines. Written from the synthetic layouts by
# `python -m pwtf.segment.scene_objects` (a stand-in for a user's clicks): one set per layout
# (segment.layouts; the chessboard's squares move the layout), picked by the composed boards.
"""

PARTS_COMMENT = """# twin.build.parts: {parts}, each a body of its own cut out of the {obj}:
# a click on each and the direction of its length per layout (segment.layouts.*.parts), and its
# size ([length, width]) and thickness as a user measures them on the {obj} (here written from
# the generated {obj}'s bars, like the clicks).
"""

LAYOUT = "board${scene.board.square_m}_scan${scan.board_square_m}"
"""``segment.layout``: the key of the layout the scan films, from the composed config's boards."""
PICK = "${segment.layouts[${segment.layout}]}"


def layout_key(scene_board_m: float, scan_board_m: float) -> str:
    """What :data:`LAYOUT` resolves to (OmegaConf writes the floats with ``str``)."""
    return f"board{float(scene_board_m)}_scan{float(scan_board_m)}"


def effective_board(scene_board_m: float, scan_board_m: float) -> float:
    """The square size the scan stage builds the world with (pwtf.synth.scan.main: the scan's
    ``board_square_m`` when set, else the scene's board)."""
    return float(scan_board_m) if float(scan_board_m) > 0 else float(scene_board_m)


def _profile_scan_board(conf_dir: Path, profile: str, seen=()) -> float:
    """``scan.board_square_m`` a profile sets (following its ``defaults`` in conf/profile), else 0."""
    data = yaml.safe_load((conf_dir / "profile" / f"{profile}.yaml").read_text()) or {}
    value = (data.get("scan") or {}).get("board_square_m")
    if value is not None:
        return float(value)
    for d in data.get("defaults", []) or []:
        name = d if isinstance(d, str) else None
        if (
            name
            and name not in ("_self_",) + tuple(seen)
            and (conf_dir / "profile" / f"{name}.yaml").is_file()
        ):
            got = _profile_scan_board(conf_dir, name, seen + (profile,))
            if got:
                return got
    return 0.0


def layout_boards(conf_dir: Path, scene: dict) -> dict[str, float]:
    """layout key -> the square size its world is built with, for every profile in conf/profile
    (the scene's own board from its conf/scene file, default pwtf.config.BoardConfig)."""
    from pwtf.config import BoardConfig

    scene_board = float(((scene.get("board") or {}).get("square_m")) or BoardConfig().square_m)
    out = {}
    for path in sorted((conf_dir / "profile").glob("*.yaml")):
        scan_board = _profile_scan_board(conf_dir, path.stem)
        out[layout_key(scene_board, scan_board)] = effective_board(scene_board, scan_board)
    return out


def layout_clicks(task: str, seed: int, distractors: int = 0, board_square_m: float = 0.04) -> dict:
    """{'points': name -> click, 'joints': joint -> click} of one generated layout (temp folder)."""
    from pwtf.segment.naming import oracle_points
    from pwtf.synth.scene import SceneConfig, generate_world

    movable, targets, _ = TASK_OBJECTS[task]
    cfg = SceneConfig(task=task, seed=seed, distractors=distractors, board_square_m=float(board_square_m))
    with tempfile.TemporaryDirectory() as td:
        generate_world(cfg, Path(td))
        points = oracle_points(Path(td) / "world.json")
        joints = _joint_clicks(task, Path(td) / "world.json")
        parts = part_specs(task, Path(td) / "world.json")
    out: dict = {"points": {n: [round(float(x), 4) for x in points[n]] for n in movable + targets}}
    if joints:
        out["joints"] = {name: j["point"] for name, j in joints.items()}
    if parts:
        out["parts"] = parts
    return out


def scene_objects(task: str, seed: int, distractors: int = 0, boards: dict[str, float] | None = None) -> dict:
    """The conf/objects entry of one synthetic scene: the clicks of each layout in ``boards``
    (layout key -> square size; default: the 4 cm board without a scan override)."""
    movable, targets, static = TASK_OBJECTS[task]
    boards = boards or {layout_key(0.04, 0.0): 0.04}
    layouts, cache = {}, {}
    for key, square in boards.items():
        if square not in cache:
            cache[square] = layout_clicks(task, seed, distractors, square)
        layouts[key] = cache[square]
    parts = _parts_config(task, layouts) if task in TASK_PARTS else {}
    if parts:  # the measured sizes are written once, under twin.build.parts
        layouts = {
            key: {
                **layout,
                "parts": {
                    n: {k: v for k, v in spec.items() if k in ("point", "yaw_deg")}
                    for n, spec in layout["parts"].items()
                },
            }
            for key, layout in layouts.items()
        }
    seg = {
        "movable": movable,
        "targets": targets,
        "layout": LAYOUT,
        "layouts": layouts,
        "points": PICK[:-1] + ".points}",
    }
    out = {"segment": seg}
    build: dict = {}
    if static:
        build["static"] = static
    materials = TASK_MATERIALS.get(task, {})
    if materials:
        build["materials"] = dict(materials)
    if task in TASK_JOINTS:
        build["joints"] = {}
        for name, spec in TASK_JOINTS[task].items():
            j = {"object": spec["object"], "link": spec["link"], "point": PICK[:-1] + f".joints.{name}}}"}
            j.update({k: v for k, v in spec.items() if k not in j})
            build["joints"][name] = j
    if parts:
        build["parts"] = parts
    if task in TASK_PLUGS:
        build["plugs"] = {name: dict(spec) for name, spec in TASK_PLUGS[task].items()}
    if build:
        out["twin"] = {"build": build}
    if materials:  # the ground-truth twin guesses masses the same way
        out["twin"]["gt"] = {"materials": dict(materials)}
    return out


def _parts_config(task: str, layouts: dict) -> dict:
    """``twin.build.parts`` of ``task``: per part its object, the interpolations of its click and
    direction (``segment.layouts.<key>.parts.<name>``) and its measured size and thickness, which
    must be the same in every layout (they move out of the layout entries)."""
    obj = TASK_PARTS[task][0]
    out: dict = {}
    for key, layout in layouts.items():
        for name, spec in layout.get("parts", {}).items():
            measured = {"size": spec["size"], "thickness": spec["thickness"]}
            if name in out and {k: out[name][k] for k in measured} != measured:
                raise ValueError(f"{task}: part '{name}' has another size in layout {key}: {measured}")
            out[name] = {
                "object": obj,
                "point": PICK[:-1] + f".parts.{name}.point}}",
                "yaw_deg": PICK[:-1] + f".parts.{name}.yaw_deg}}",
                **measured,
            }
    return out


def xylophone_bars(world) -> list[tuple[str, list[float], float, list[float], float]]:
    """lowest_tune's parts: each bar of the goal's ``bars`` (separate static bodies in the world):
    the top centre of the bar, the yaw of its length (the bar's y axis), [length, width] and
    thickness."""
    import numpy as np
    import pybullet as p

    goal = world.goal
    poses = {o.name: o.pose for o in world.objects}
    half_w, half_t = goal["bar_half_width"], goal["bar_half_thickness"]
    out = []
    for bar in goal["bars"]:
        pose = poses[bar["name"]]
        R = np.array(p.getMatrixFromQuaternion(pose.quaternion)).reshape(3, 3)
        top = np.asarray(pose.position) + R[:, 2] * half_t
        yaw = math.degrees(math.atan2(R[1, 1], R[0, 1]))
        out.append((bar["name"], top.tolist(), yaw, [bar["length"], 2 * half_w], 2 * half_t))
    return out


TASK_PARTS["lowest_tune"] = ("xylophone", xylophone_bars)


def part_specs(task: str, world_json: Path) -> dict:
    """name -> {point, yaw_deg, size, thickness} of ``task``'s named parts (:data:`TASK_PARTS`) in
    a generated world (rounded as a user would write them)."""
    from pwtf import schemas

    if task not in TASK_PARTS:
        return {}
    world = schemas.load(world_json, schemas.World)
    return {
        name: {
            "point": [round(float(x), 4) for x in top],
            "yaw_deg": round(float(yaw), 2),
            "size": [round(float(x), 4) for x in size],
            "thickness": round(float(thickness), 4),
        }
        for name, top, yaw, size, thickness in TASK_PARTS[task][1](world)
    }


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


def write_all(conf_dir: Path, scenes: list[str] | None = None) -> list[Path]:
    """Write conf/objects/<scene>.yaml for every synthetic scene of a known task (or ``scenes``)."""
    written = []
    paths = sorted((conf_dir / "scene").glob("*.yaml"))
    for path in tqdm(paths, desc="conf/objects", unit="scene"):
        if scenes and path.stem not in scenes:
            continue
        scene = yaml.safe_load(path.read_text())
        scene = scene.get("scene", scene) if "task" not in scene else scene
        if scene.get("kind", "synthetic") != "synthetic" or scene.get("task") not in TASK_OBJECTS:
            continue
        data = scene_objects(
            scene["task"],
            int(scene.get("seed", 0)),
            int(scene.get("distractors", 0)),
            layout_boards(conf_dir, scene),
        )
        out = conf_dir / "objects" / path.name
        out.parent.mkdir(exist_ok=True)
        header = HEADER.format(scene=path.stem)
        if scene["task"] in TASK_PARTS:
            parts = list(data["twin"]["build"]["parts"])
            obj = TASK_PARTS[scene["task"]][0]
            header += PARTS_COMMENT.format(parts=f"{parts[0]} .. {parts[-1]}", obj=obj)
        write_text(out, header + yaml.safe_dump(data, sort_keys=False), stage="config")
        written.append(out)
    return written


def cli(argv=None) -> list[Path]:
    """``python -m pwtf.segment.scene_objects [conf_dir [scene ...]]``: regenerate conf/objects."""
    import argparse

    from pwtf.config import CONF_DIR

    parser = argparse.ArgumentParser(
        prog="python -m pwtf.segment.scene_objects",
        description="Write conf_dir/objects/<scene>.yaml (the task's objects, static targets, "
        "materials, joints, named parts and one click per object per layout) for the synthetic scenes "
        "of conf_dir/scene from their generated layouts.",
    )
    parser.add_argument("conf_dir", nargs="?", type=Path, default=CONF_DIR, help=f"default {CONF_DIR}")
    parser.add_argument("scenes", nargs="*", help="only these scenes (default: every synthetic scene)")
    args = parser.parse_args(argv)
    written = write_all(args.conf_dir, args.scenes or None)
    for path in written:
        print(path)
    return written


if __name__ == "__main__":
    cli(sys.argv[1:])
