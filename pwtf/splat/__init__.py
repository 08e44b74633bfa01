"""Gaussian surfel model, renderers (torch / numba / gsplat), training and PLY I/O."""

from .model import Gaussians, from_points, random_gaussians
from .render import RenderOutput, project, render

__all__ = ["Gaussians", "RenderOutput", "from_points", "project", "random_gaussians", "render"]
