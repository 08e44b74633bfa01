"""Where an episode comes from: the scene, the ground-truth world and the twin it was planned with.

The plan stage records :func:`episode_provenance` in episode.json (``provenance``) so the score
stage can tell a world.json of another scene from a badly reconstructed twin without comparing
object positions (issue 8: ci unplug_charger_s1's reconstructed charger sits 6.2 cm from the true
one, and the position check read that as another scene's ground truth). Only the world's identity
is recorded (task, layout seed, a hash of the file's bytes), never its object states.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

PROVENANCE_VERSION = 1


def file_sha256(path) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def world_identity(world_json, world) -> dict[str, Any]:
    """The identity of a ground-truth world: its task, layout seed and the SHA-256 of world.json."""
    return {"task": world.task, "seed": int(world.seed), "sha256": file_sha256(world_json)}


def episode_provenance(scene: str, world_json, world, twin_json, twin) -> dict[str, Any]:
    """What episode.json's ``provenance`` holds: the scene name, the world's identity
    (:func:`world_identity`) and the twin's scene name and SHA-256 of twin.json."""
    return {
        "version": PROVENANCE_VERSION,
        "scene": scene or twin.scene,
        "world": world_identity(world_json, world),
        "twin": {"scene": twin.scene, "sha256": file_sha256(twin_json)},
    }


def scene_manifest_of_world(world_json):
    """The scene manifest (data/scenes/<S>/scene.json) whose ground truth is this world.json, or
    None when world.json does not sit in a scene folder (a file passed by hand, a test's copy)."""
    from pwtf import schemas
    from pwtf.io import StageError
    from pwtf.schemas import SceneManifest

    world_dir = Path(world_json).resolve().parent
    manifest_file = world_dir.parent / "scene.json"
    if not manifest_file.is_file():
        return None
    try:
        manifest = schemas.load(manifest_file, SceneManifest)
    except StageError:  # an unreadable manifest identifies nothing; the other checks still run
        return None
    if not manifest.ground_truth or (world_dir.parent / manifest.ground_truth).resolve() != world_dir:
        return None
    return manifest
