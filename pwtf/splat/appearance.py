"""What a fit learns besides the surfels: the background seen along each ray, and per-frame exposure.

* **Background** as a function of the viewing direction: real SH of the world ray direction up to
  ``degree`` (an environment at infinity). A scan's backdrop (the renderer's sky, a wall, a cloth)
  has no SfM points and so no surfels; a constant colour cannot follow its shading across views.
* **Exposure**: one gain per training frame and channel, ``rgb_frame = gain_v * rgb_scene``
  (auto-exposure drift and white balance of a handheld scan). The gains are stored as logs; after
  the fit their mean is folded into the surfel colours and the background, so the scene's colour
  scale is the frames' geometric-mean exposure. A frame never seen in training (held-out, planning)
  has no gain: evaluation reports PSNR both raw and with the least-squares gain of each frame
  (:func:`matched_gain`), the usual practice for scans with auto-exposure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from .model import SH_C0, sh_basis


@dataclass
class Appearance:
    """Background SH coefficients and per-view log gains.

    Attributes:
        bg_dc: (3,) degree-0 SH coefficients of the background (rgb = 0.5 + C0 dc + ...).
        bg_rest: (K,3) higher bands (K = (degree+1)^2 - 1, 0 allowed = constant background).
        log_gains: (V,3) per-view log gains (V = 0 allowed = no exposure model).
    """

    bg_dc: Tensor
    bg_rest: Tensor
    log_gains: Tensor

    @staticmethod
    def create(background, degree: int = 0, views: int = 0, dtype=torch.float32, device="cpu") -> Appearance:
        bg = torch.as_tensor(np.asarray(background, float), dtype=dtype, device=device)
        return Appearance(
            bg_dc=(bg - 0.5) / SH_C0,
            bg_rest=torch.zeros((degree + 1) ** 2 - 1, 3, dtype=dtype, device=device),
            log_gains=torch.zeros(views, 3, dtype=dtype, device=device),
        )

    @property
    def degree(self) -> int:
        return int(round(math.sqrt(self.bg_rest.shape[0] + 1))) - 1

    def params(self) -> dict[str, Tensor]:
        return {"bg_dc": self.bg_dc, "bg_rest": self.bg_rest, "log_gains": self.log_gains}

    def requires_grad_(self, flag: bool = True) -> Appearance:
        for v in self.params().values():
            v.requires_grad_(flag)
        return self

    def detach(self) -> Appearance:
        return Appearance(**{k: v.detach() for k, v in self.params().items()})

    def state_dict(self) -> dict[str, Tensor]:
        return {k: v.detach().cpu() for k, v in self.params().items()}

    @staticmethod
    def from_state_dict(state: dict[str, Tensor]) -> Appearance:
        return Appearance(state["bg_dc"], state["bg_rest"], state["log_gains"])

    def to_json(self) -> dict:
        return {
            "background_sh_degree": self.degree,
            "background_sh_dc": self.bg_dc.detach().cpu().tolist(),
            "background_sh_rest": self.bg_rest.detach().cpu().tolist(),
            "note": "background(d) = 0.5 + C0 dc + sum_k basis_k(d) rest_k, d = world ray direction "
            "(3DGS SH order); colours clamp to [0,1]",
        }

    def background(self, K, c2w, width: int, height: int) -> Tensor:
        """(H,W,3) background colour of each pixel's ray (clamped to [0,1])."""
        dev, dt = self.bg_dc.device, self.bg_dc.dtype
        K = torch.as_tensor(np.asarray(K) if not isinstance(K, Tensor) else K).to(dev, dt)
        c2w = torch.as_tensor(np.asarray(c2w) if not isinstance(c2w, Tensor) else c2w).to(dev, dt)
        base = 0.5 + SH_C0 * self.bg_dc
        if self.bg_rest.shape[0] == 0:
            return base.clamp(0, 1).expand(height, width, 3)
        v, u = torch.meshgrid(
            torch.arange(height, dtype=dt, device=dev),
            torch.arange(width, dtype=dt, device=dev),
            indexing="ij",
        )
        rays = torch.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], torch.ones_like(u)], -1)
        d = rays @ c2w[:3, :3].T
        d = d / d.norm(dim=-1, keepdim=True)
        basis = sh_basis(d.reshape(-1, 3), self.degree)  # (HW,K)
        rgb = base + basis @ self.bg_rest
        return rgb.reshape(height, width, 3).clamp(0, 1)

    def gain(self, view: int | None) -> Tensor:
        """(3,) gain of training view ``view`` relative to the mean exposure (1 if None)."""
        if view is None or self.log_gains.shape[0] == 0:
            return torch.ones(3, dtype=self.bg_dc.dtype, device=self.bg_dc.device)
        return torch.exp(self.log_gains[view])

    def composite(self, rgb_fg: Tensor, alpha: Tensor, K, c2w, view: int | None = None) -> Tensor:
        """Frame colour: gain * (surfels over black + (1 - alpha) * background)."""
        H, W = alpha.shape
        img = rgb_fg + (1 - alpha)[..., None] * self.background(K, c2w, W, H)
        return img * self.gain(view)


def fold_mean_gain(gaussians, app: Appearance):
    """Move the training frames' mean log gain into the surfel colours and background (exact for
    SH degree 0 colours above 0), leaving gains of mean zero. Returns (gaussians, appearance)."""
    if app.log_gains.shape[0] == 0:
        return gaussians, app
    with torch.no_grad():
        m = app.log_gains.mean(0)
        s = torch.exp(m)
        rgb0 = 0.5 + SH_C0 * gaussians.sh_dc
        sh_dc = (rgb0 * s - 0.5) / SH_C0
        sh_rest = gaussians.sh_rest * s
        bg0 = 0.5 + SH_C0 * app.bg_dc
        app2 = Appearance((bg0 * s - 0.5) / SH_C0, app.bg_rest * s, app.log_gains - m)
        return gaussians.replace(sh_dc=sh_dc, sh_rest=sh_rest), app2


def matched_gain(render_rgb: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """(3,) per-channel least-squares gain g minimising |g * render - truth|^2 (exposure match)."""
    r = np.asarray(render_rgb, np.float64).reshape(-1, 3)
    t = np.asarray(truth, np.float64).reshape(-1, 3)
    return (r * t).sum(0) / np.maximum((r * r).sum(0), 1e-12)
