"""Poses: pycolmap SfM, Sim(3) alignment into the metric table frame, exports."""
