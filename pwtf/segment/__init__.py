"""Segmentation of the scene mesh into named movable objects (see :mod:`pwtf.segment.stage`)."""

from pwtf.segment.config import SegmentConfig
from pwtf.segment.stage import Segmentation, main, segment

__all__ = ["SegmentConfig", "Segmentation", "main", "segment"]
