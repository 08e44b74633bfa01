"""Helpers for the score tests."""

import json
import shutil


def copy_episode(src, dst, edit_trajectory=None, edit_episode=None):
    """A copy of an episode folder with its trajectory.json / episode.json edited."""
    shutil.copytree(src, dst)
    for name, edit in (("trajectory.json", edit_trajectory), ("episode.json", edit_episode)):
        if edit is not None:
            data = json.loads((dst / name).read_text())
            edit(data)
            (dst / name).write_text(json.dumps(data))
    return dst
