"""Future fidelity: how well the twin's predicted state after a step matches the real one.

Both worlds are rendered the same way (pybullet's TinyRenderer from the step's chosen twin view,
like :func:`pwtf.sim.render.tiny_render`), with a segmentation mask. The comparison reports the
PSNR of the two RGB images and, per object, the IoU of its masks (objects matched by their
ground-truth names).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

import numpy as np
import pybullet as p

from pwtf.geometry import pybullet_projection_matrix, pybullet_view_matrix
from pwtf.schemas import View
from pwtf.sim.render import hide_arm, scaled_K


def _arm_alpha(lw, alpha: float) -> None:
    """Show (1) or hide (0) the arm links that :func:`pwtf.sim.render.hide_arm` hides (the Panda's
    links are plain white)."""
    for link in range(-1, 8):
        p.changeVisualShape(lw.robot.body, link, rgbaColor=[1, 1, 1, alpha], physicsClientId=lw.client)


def render_rgb_seg(lw, view: View, size: int = 128, show_arm: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(uint8 RGB (size, size, 3), int32 body-id mask (size, size), -1 = background) of a loaded world.

    ``lw`` is anything with ``client`` and ``robot`` (a LoadedWorld or a TwinWorld). Without
    ``show_arm`` only the gripper is drawn, as the planner's futures are; the arm stays hidden in
    that client between renders (:func:`pwtf.sim.render.hide_arm`), ``show_arm`` shows it for
    this render only.
    """
    robot = getattr(lw, "robot", None)
    if robot is not None:
        hide_arm(lw)
        if show_arm:
            _arm_alpha(lw, 1.0)
    try:
        K = scaled_K(view, size, size)
        _, _, rgba, _, seg = p.getCameraImage(
            size,
            size,
            viewMatrix=pybullet_view_matrix(np.array(view.c2w)),
            projectionMatrix=pybullet_projection_matrix(K, size, size, near=0.02, far=5.0),
            renderer=p.ER_TINY_RENDERER,
            shadow=0,
            physicsClientId=lw.client,
        )
    finally:
        if robot is not None and show_arm:
            _arm_alpha(lw, 0.0)
    rgb = np.asarray(rgba, np.uint8).reshape(size, size, 4)[..., :3].copy()
    mask = np.asarray(seg, np.int64).reshape(size, size)
    # Without the link-index flag the mask holds body ids; keep the low bits to be safe.
    mask = np.where(mask >= 0, mask & ((1 << 24) - 1), -1).astype(np.int32)
    return rgb, mask


def psnr(a: np.ndarray, b: np.ndarray, cap: float = 100.0) -> float:
    """Peak signal-to-noise ratio of two uint8 images in dB (``cap`` for identical images)."""
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    if a.shape != b.shape:
        raise ValueError(f"image shapes differ: {a.shape} vs {b.shape}")
    mse = float(np.mean((a - b) ** 2))
    if mse <= 0:
        return cap
    return float(min(cap, 10.0 * math.log10(255.0**2 / mse)))


def mask_iou(a: np.ndarray, b: np.ndarray) -> float | None:
    """Intersection over union of two boolean masks; None when both are empty."""
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    union = int(np.count_nonzero(a | b))
    if union == 0:
        return None
    return float(np.count_nonzero(a & b) / union)


def object_ious(
    mask_a: np.ndarray,
    ids_a: Mapping[str, int],
    mask_b: np.ndarray,
    ids_b: Mapping[str, int],
    names: Iterable[str],
) -> dict[str, float | None]:
    """Per object name: IoU of its pixels in mask A (body ids ``ids_a``) and mask B (``ids_b``)."""
    out: dict[str, float | None] = {}
    for n in names:
        if n not in ids_a or n not in ids_b:
            out[n] = None
            continue
        out[n] = mask_iou(mask_a == ids_a[n], mask_b == ids_b[n])
    return out


def mean_or_none(values: Iterable[float | None]) -> float | None:
    vals = [float(v) for v in values if v is not None]
    return float(np.mean(vals)) if vals else None
