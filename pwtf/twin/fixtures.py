"""Ground-truth twins for tests and benchmarks: a synthetic world plus its exported twin."""

from __future__ import annotations

from pathlib import Path

from pwtf.synth.scene import SceneConfig, generate_world
from pwtf.twin.export_gt import export_ground_truth_twin


def make_gt_twin(task: str, seed: int, root, distractors: int = 0) -> tuple[Path, Path]:
    """Generate the world under ``root``/world and its GT twin under ``root``/twin.

    Returns (world.json, twin.json).
    """
    root = Path(root)
    generate_world(SceneConfig(task=task, seed=seed, distractors=distractors), root / "world")
    twin = export_ground_truth_twin(root / "world" / "world.json", root / "twin", scene=f"{task}_{seed}")
    return root / "world" / "world.json", twin


_CACHE: dict[tuple[str, int, int], tuple[Path, Path]] = {}


def cached_gt_twin(task: str, seed: int, tmp_path_factory, distractors: int = 0) -> tuple[Path, Path]:
    """:func:`make_gt_twin` once per (task, seed, distractors) in a pytest session (several test
    folders share it). The twin must not be modified by its users."""
    key = (task, seed, distractors)
    if key not in _CACHE:
        _CACHE[key] = make_gt_twin(task, seed, tmp_path_factory.mktemp(f"{task}_{seed}"), distractors)
    return _CACHE[key]
