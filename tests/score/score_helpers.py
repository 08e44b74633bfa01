"""Helpers for the score tests."""

import json
import shutil


def copy_episode(src, dst, edit_trajectory=None, edit_episode=None, edit_twin=None):
    """A copy of an episode folder with its trajectory.json / episode.json / twin.json edited."""
    shutil.copytree(src, dst)
    edits = (("trajectory.json", edit_trajectory), ("episode.json", edit_episode), ("twin.json", edit_twin))
    for name, edit in edits:
        if edit is not None:
            data = json.loads((dst / name).read_text())
            edit(data)
            (dst / name).write_text(json.dumps(data))
    return dst
