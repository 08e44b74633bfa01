"""Fixtures for the mesh tests: a pybullet tabletop and true depth scans of it (see mesh_scene)."""

import pybullet as p
import pytest
from mesh_scene import BOX, H, K, W, build_world, orbit, render, true_surface


@pytest.fixture(scope="session")
def bullet():
    cid = p.connect(p.DIRECT)
    build_world(cid)
    yield cid
    p.disconnect(cid)


@pytest.fixture(scope="session")
def scan(bullet):
    """24 true depth/colour frames of the scene: dict(depths, colors, c2ws, K, gt, cfg)."""
    c2ws = orbit()
    frames = [render(bullet, c) for c in c2ws]
    return {
        "depths": [f[0] for f in frames],
        "colors": [f[1] for f in frames],
        "c2ws": c2ws,
        "K": K.copy(),
        "gt": true_surface(),
        "cfg": BOX,
        "width": W,
        "height": H,
    }
