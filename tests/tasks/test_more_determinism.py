"""The six added tasks build the same layout and assets from the same seed (DVC's cache stays honest)."""

from __future__ import annotations

import numpy as np
import pytest
from more_helpers import small_textures

from pwtf import schemas
from pwtf.synth import world as W
from pwtf.tasks import get_task

TASKS = ("clean_up", "water_plant", "play_drum", "lowest_tune", "unplug_charger", "pair_shoes")


def _build(task, root, monkeypatch):
    small_textures(monkeypatch)
    rng = np.random.default_rng(11)
    layout = get_task(task).build(rng, 1, W.AssetWriter(root), keep_out=[(-0.07, 0.31, -0.07, 0.27)])
    return [schemas.to_dict(o) for o in layout.objects], layout.goal


@pytest.mark.parametrize("task", TASKS)
def test_same_seed_same_layout_and_assets(task, tmp_path, monkeypatch):
    a = _build(task, tmp_path / "a", monkeypatch)
    b = _build(task, tmp_path / "b", monkeypatch)
    assert a == b
    names = {o["name"] for o in a[0]}
    assert len(names) == len(a[0]) and "distractor_0" in names
    for f in (tmp_path / "a").rglob("*"):
        if f.is_file():
            assert (tmp_path / "b" / f.relative_to(tmp_path / "a")).read_bytes() == f.read_bytes(), f
