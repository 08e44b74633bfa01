"""Where each stage's artifacts live (the artifact contract of ARCHITECTURE.md), per scene."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from pwtf.config import REPO


@dataclass(frozen=True)
class ScenePaths:
    scene: str
    root: Path = REPO / "data"

    def stage_config(self, stage: str) -> Path:
        return self.root / "config" / self.scene / f"{stage}.yaml"

    @property
    def scan(self) -> Path:
        """Synthetic scan: scan.mp4, gt/ (world.json, cameras.json, depth/masks), pictures."""
        return self.root / "scenes" / self.scene

    @property
    def video(self) -> Path:
        return self.scan / "scan.mp4"

    @property
    def gt(self) -> Path:
        return self.scan / "gt"

    def stage(self, stage: str) -> Path:
        """Output folder of a reconstruction/planning stage: data/<stage>/<scene>/."""
        return self.root / stage / self.scene
