"""Closing an open, noisy TSDF-like shell: the closed mesh keeps the true volume, centre of mass
and extent (no smoothing spikes)."""

import numpy as np
import pytest
import trimesh
from heightfield_mesh import heightfield_mesh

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


def _heightfield(blocks) -> trimesh.Trimesh:
    return heightfield_mesh(blocks, x_start=0.45)


@pytest.mark.parametrize("on_strip", [True, False])
def test_a_solid_standing_on_another_object_starts_at_its_top(on_strip):
    """A charger (4 x 3 cm, 2.4 cm tall) plugged into the top of a power strip (3.5 cm tall): only
    its part above the strip is seen, and the strip's top under it never is. Its solid used to
    reach through the strip down to the table (2.4x the volume); it now starts at the height of
    the scene around its footprint. The same charger standing on the table is unchanged."""
    from pwtf.segment.stage import Segmentation

    base = 0.035 if on_strip else 0.0
    charger = (0.58, 0.62, 0.0, 0.03, base + 0.024)
    blocks = [(0.5, 0.7, -0.03, 0.06, 0.035)] if on_strip else [(0.5, 0.7, 0.07, 0.09, 0.035)]
    mesh = _heightfield(blocks + [charger])
    plane = Plane(np.array([0.0, 0.0, 1.0]), 0.0)
    c = mesh.triangles_center
    own = (c[:, 0] > 0.578) & (c[:, 0] < 0.622) & (c[:, 1] > -0.002) & (c[:, 1] < 0.032)
    own &= c[:, 2] > base + 1e-3
    labels = own.astype(np.int64)
    seg = Segmentation(mesh, plane, [], [], labels, np.zeros(len(mesh.vertices), np.int64))
    cfg = R.ReconstructConfig()
    floor = R.support_height(seg, 0, cfg)
    assert floor == pytest.approx(base, abs=0.002)
    surface = mesh.submesh([np.nonzero(own)[0]], append=True)
    solid = R.solid_from_surface(surface, plane, 0.002, smooth=0, floor=floor)
    true_volume = 0.04 * 0.03 * 0.024
    assert solid.volume == pytest.approx(true_volume, rel=0.15)
    assert solid.centroid[2] == pytest.approx(base + 0.012, abs=0.002)
    if on_strip:  # the old behaviour: down to the table
        assert R.solid_from_surface(surface, plane, 0.002, smooth=0).volume > 2 * true_volume
        # The strip (object 2) never showed its top under the charger: its solid is filled there.
        strip = (c[:, 0] > 0.498) & (c[:, 0] < 0.702) & (c[:, 1] > -0.032) & (c[:, 1] < 0.062)
        strip &= ~own & (c[:, 2] > 1e-3)
        labels[strip] = 2
        seg = Segmentation(mesh, plane, [], [], labels, np.zeros(len(mesh.vertices), np.int64))
        assert R.support_of(seg, 0, cfg) == (pytest.approx(base, abs=0.002), 2)
        strip_surface = mesh.submesh([np.nonzero(strip)[0]], append=True)
        strip_volume = 0.2 * 0.09 * 0.035
        filled = R.solid_from_surface(strip_surface, plane, 0.002, 0, 0.0, [(surface.vertices, floor)])
        assert filled.volume == pytest.approx(strip_volume, rel=0.04)
        assert R.solid_from_surface(strip_surface, plane, 0.002, smooth=0).volume < 0.96 * strip_volume
