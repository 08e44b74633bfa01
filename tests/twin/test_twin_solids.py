"""Closing an open, noisy TSDF-like shell: the closed mesh keeps the true volume, centre of mass
and extent (no smoothing spikes)."""

import numpy as np
import pytest
import trimesh

from pwtf.segment.plane import Plane
from pwtf.twin import reconstruct as R


def noisy_open_shell(true: trimesh.Trimesh, noise: float, seed: int = 0) -> trimesh.Trimesh:
    """The true surface, finely tessellated, without the faces on the table, with vertex noise."""
    m = true.copy()
    for _ in range(3):
        m = m.subdivide()
    m.update_faces(m.triangles_center[:, 2] > 2e-3)
    m.remove_unreferenced_vertices()
    m.vertices = m.vertices + np.random.default_rng(seed).normal(0, noise, m.vertices.shape)
    return m


@pytest.mark.parametrize("shape", ["box", "lying cylinder"])
def test_noisy_open_shell_closes_to_the_true_solid(shape):
    if shape == "box":
        true = trimesh.creation.box([0.1, 0.06, 0.04])
    else:  # a cucumber-like cylinder lying on the table
        true = trimesh.creation.cylinder(0.02, 0.14, sections=48)
        true.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    # Far from the coordinate origin, where the cucumber_basket objects stand.
    true.apply_translation(np.array([0.75, -0.13, 0.0]) - [0, 0, true.bounds[0][2]])
    shell = noisy_open_shell(true, noise=0.001)
    solid = R.solid_from_surface(shell, Plane(np.array([0.0, 0.0, 1.0]), 0.0), 0.002, smooth=5)
    m = solid.mesh
    com_err = np.linalg.norm(m.center_mass - true.center_mass)
    out = np.abs(m.bounds - true.bounds).max()
    print(
        f"\n{shape}: volume {m.volume / true.volume:.3f} x true, com error {com_err * 1000:.2f} mm, "
        f"bounds off by {out * 1000:.1f} mm"
    )
    # Seen (box / cylinder): volume 0.996 / 1.007, com 0.30 / 0.22 mm, bounds 4.1 / 3.1 mm; the old
    # trimesh Taubin filter threw ~1 % of the vertices 8 cm out (bounds off by 80 mm).
    assert m.volume == pytest.approx(true.volume, rel=0.05)
    assert com_err < 0.002
    assert out < 0.006
    assert solid.volume == pytest.approx(true.volume, rel=0.05)
    assert np.linalg.norm(solid.centroid - true.center_mass) < 0.002
