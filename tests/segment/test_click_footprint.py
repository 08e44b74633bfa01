"""A click names the candidate whose footprint holds it: the middle of a basket, whose TSDF mesh has
walls but little floor, is far from every vertex (cucumber_basket_s0, default profile: 6.8 cm, and
the stage failed with "object 'basket' was not found")."""

from __future__ import annotations

import numpy as np
import pytest

from pwtf.io import StageError
from pwtf.segment import naming
from pwtf.segment.config import SegmentConfig
from pwtf.segment.proposals import Candidate


def _candidate(index: int, pts: np.ndarray, offset: int) -> Candidate:
    return Candidate(
        index=index,
        kind="geometry",
        faces=np.arange(0),
        vertices=np.arange(offset, offset + len(pts)),
        centroid=pts.mean(0),
        bounds=np.stack([pts.min(0), pts.max(0)]),
        area=0.0,
    )


def _walls(centre, half: float, height: float) -> np.ndarray:
    """Vertices of four walls of a box open at the top and the bottom (no floor)."""
    s = np.linspace(-half, half, 21)
    z = np.linspace(0.0, height, 6)
    ring = np.concatenate(
        [np.stack([s, np.full_like(s, -half)], 1), np.stack([s, np.full_like(s, half)], 1)]
        + [np.stack([np.full_like(s, -half), s], 1), np.stack([np.full_like(s, half), s], 1)]
    )
    pts = np.array([[x, y, h] for x, y in ring for h in z])
    return pts + np.asarray(centre, float)


@pytest.fixture
def scene():
    basket = _walls([0.5, 0.1, 0.0], 0.14, 0.05)
    stick = np.stack([np.linspace(0.7, 0.9, 30), np.full(30, -0.15), np.full(30, 0.01)], 1)
    vertices = np.concatenate([basket, stick])
    return vertices, [_candidate(0, basket, 0), _candidate(1, stick, len(basket))]


def test_click_inside_open_basket_names_it(scene):
    vertices, cands = scene
    click = [0.5, 0.1, 0.027]  # the basket's middle: 14 cm from its walls
    assert np.linalg.norm(vertices - click, axis=1).min() > 0.1
    assert naming.nearest_candidate(click, cands, vertices) == (0, 0.0)
    how = naming.assign_names(
        [("basket", "target")], cands, [], vertices, None, SegmentConfig(), {"basket": click}
    )
    assert how["basket"]["how"] == "point" and cands[0].name == "basket"


def test_near_vertex_still_wins_and_bare_table_still_fails(scene):
    vertices, cands = scene
    idx, dist = naming.nearest_candidate([0.8, -0.15, 0.012], cands, vertices)
    assert idx == 1 and dist < 0.005
    # beside the basket on the bare table, and above it: neither is the basket
    for click in ([0.5, 0.3, 0.01], [0.5, 0.1, 0.2]):
        with pytest.raises(StageError, match="was not found"):
            naming.assign_names(
                [("basket", "target")], cands, [], vertices, None, SegmentConfig(), {"basket": click}
            )
