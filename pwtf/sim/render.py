"""Cheap future renderer: pybullet's TinyRenderer from a twin view, scaled down.

A stand-in for the splat layered renderer: any function ``(tw, view, size) -> uint8 (size, size, 3)``
can replace :func:`tiny_render` in the planner (it must be a module-level function so worker
processes can receive it).
"""

from __future__ import annotations

import numpy as np
import pybullet as p

from pwtf.geometry import pybullet_projection_matrix, pybullet_view_matrix
from pwtf.schemas import View


def scaled_K(view: View, width: int, height: int) -> np.ndarray:
    """The view's intrinsics for an image of ``width`` x ``height`` (pixel centres at integers)."""
    K = np.array(view.K, float)
    sx, sy = width / view.width, height / view.height
    out = K.copy()
    out[0, 0], out[1, 1] = K[0, 0] * sx, K[1, 1] * sy
    out[0, 2] = (K[0, 2] + 0.5) * sx - 0.5
    out[1, 2] = (K[1, 2] + 0.5) * sy - 0.5
    return out


def hide_arm(tw) -> None:
    """Make the arm links (base .. link8) invisible, keeping hand and fingers: the paper draws only
    the gripper, and TinyRenderer spends most of its time on the arm's meshes (~4x faster)."""
    # Remembered on the world itself: pybullet reuses client ids after a disconnect, so a global
    # (client, body) cache would skip hiding the arm of a later world that got the same ids.
    if getattr(tw, "_arm_hidden", False):
        return
    for link in range(-1, 8):
        p.changeVisualShape(tw.robot.body, link, rgbaColor=[1, 1, 1, 0], physicsClientId=tw.client)
    tw._arm_hidden = True


def tiny_render(tw, view: View, size: int = 128) -> np.ndarray:
    """RGB image of the twin's current simulator state from ``view`` (TinyRenderer, no shadows),
    gripper only (see :func:`hide_arm`)."""
    hide_arm(tw)
    return tiny_render_full(tw, view, size)


def tiny_render_full(tw, view: View, size: int = 128) -> np.ndarray:
    """Like :func:`tiny_render` but draws whatever is visible (the whole arm unless hidden)."""
    K = scaled_K(view, size, size)
    _, _, rgba, _, _ = p.getCameraImage(
        size,
        size,
        viewMatrix=pybullet_view_matrix(np.array(view.c2w)),
        projectionMatrix=pybullet_projection_matrix(K, size, size, near=0.02, far=5.0),
        renderer=p.ER_TINY_RENDERER,
        shadow=0,
        flags=p.ER_NO_SEGMENTATION_MASK,
        physicsClientId=tw.client,
    )
    return np.asarray(rgba, np.uint8).reshape(size, size, 4)[..., :3].copy()


def blank_render(tw, view: View, size: int = 128) -> np.ndarray:
    """A black image: for critics that ignore images (the oracle) when render time matters."""
    return np.zeros((size, size, 3), np.uint8)
