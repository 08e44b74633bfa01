"""Gaussian surfel model, renderers (torch / numba / gsplat), training and PLY I/O."""

from .model import Gaussians, from_points, random_gaussians
from .ply import read_ply, write_ply
from .render import RenderOutput, project, render
from .train import SplatTrainConfig, evaluate, fit

__all__ = [
    "Gaussians",
    "RenderOutput",
    "SplatTrainConfig",
    "evaluate",
    "fit",
    "from_points",
    "project",
    "random_gaussians",
    "read_ply",
    "render",
    "write_ply",
]
