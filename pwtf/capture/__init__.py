"""Capture: video or photo folder -> keyframes (sharpness, spacing)."""
