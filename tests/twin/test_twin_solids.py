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


def _filleted_box_shell(size, fillet: float, step: float = 0.001):
    """(the true box, a height field of it whose surface slopes from ``fillet`` up its walls down
    to the table ``fillet`` out from them, the table cut away): the skirt a TSDF leaves in the
    concave corner where an object meets the table, on an open shell as the segmentation cuts it."""
    sx, sy, sz = size
    centre = np.array([0.6, -0.1])
    xs = np.arange(-sx / 2 - 2 * fillet, sx / 2 + 2 * fillet + 1e-9, step)
    ys = np.arange(-sy / 2 - 2 * fillet, sy / 2 + 2 * fillet + 1e-9, step)
    gx, gy = np.meshgrid(xs, ys)
    out = np.maximum(np.abs(gx) - sx / 2, np.abs(gy) - sy / 2)  # > 0 outside the box
    z = np.where(out <= 0, sz, np.clip(fillet - out, 0.0, None))
    ny, nx = gx.shape
    verts = np.stack([gx.ravel() + centre[0], gy.ravel() + centre[1], z.ravel()], 1)
    i, j = np.meshgrid(np.arange(ny - 1), np.arange(nx - 1), indexing="ij")
    a = (i * nx + j).ravel()
    faces = np.concatenate([np.stack([a, a + 1, a + nx + 1], 1), np.stack([a, a + nx + 1, a + nx], 1)])
    shell = trimesh.Trimesh(verts, faces, process=False)
    shell.update_faces(shell.triangles_center[:, 2] > 1e-4)  # the table is not the object's
    shell.remove_unreferenced_vertices()
    true = trimesh.creation.box(size)
    true.apply_translation([centre[0], centre[1], sz / 2])
    return true, shell


def test_the_tsdf_skirt_at_the_table_is_trimmed():
    """A sponge-sized box whose surface flares 5 mm out at the table (the fillet a TSDF rounds into
    the concave corner; clean_up_s0's default twin: its sponge's bottom 3 mm was 11 mm longer and
    8 mm wider than its middle). Untrimmed, the solid's footprint is the skirt's; trimmed
    (twin.build.skirt_height_m), the box's, within a voxel and the smoothing."""
    true, shell = _filleted_box_shell([0.09, 0.055, 0.028], 0.005)
    plane = Plane(np.array([0.0, 0.0, 1.0]), 0.0)
    raw = R.solid_from_surface(shell, plane, 0.002, smooth=5)
    trimmed = R.solid_from_surface(shell, plane, 0.002, smooth=5, skirt=(0.006, 0.008))

    def footprint(solid):
        lo, hi = solid.mesh.bounds
        return hi[:2] - lo[:2]

    print("\nfootprint raw", footprint(raw), "trimmed", footprint(trimmed), "true", true.extents[:2])
    assert np.all(footprint(raw) > true.extents[:2] + 0.006)
    assert np.all(np.abs(footprint(trimmed) - true.extents[:2]) < 0.004)
    assert trimmed.volume == pytest.approx(true.volume, rel=0.06)
    assert trimmed.mesh.bounds[1][2] == pytest.approx(raw.mesh.bounds[1][2], abs=1e-6)


def test_the_trim_keeps_a_basket_floor_and_a_low_object():
    """The trim takes only columns outside the tall part's footprint: a basket's floor (2 voxels,
    inside its walls) stays, and an object nowhere taller than twice the skirt (a 4 mm slab) is
    left as it is."""
    occ = np.zeros((30, 20, 12), bool)
    occ[2:28, 2:18, :2] = True  # floor
    occ[2:28, 2:4, :] = occ[2:28, 16:18, :] = True  # walls
    occ[2:4, 2:18, :] = occ[26:28, 2:18, :] = True
    skirt = occ.copy()
    skirt[0:30, 0:2, 0] = True  # a one-voxel skirt outside one wall
    out = R.trim_skirt(skirt, 0.002, 0.006, 0.008)
    assert np.array_equal(out, occ)
    slab = np.zeros((20, 20, 4), bool)
    slab[2:18, 2:18, :2] = True
    assert np.array_equal(R.trim_skirt(slab, 0.002, 0.006, 0.008), slab)


def test_fitted_hulls_sit_on_the_mesh():
    """V-HACD hulls its own voxels and stands proud of the mesh (the sponge's hull 1.2 mm a side);
    each fitted hull is the convex hull of the mesh vertices inside it, at most
    HULL_MAX_VERTICES of them, so it lies inside the proud one and close to the
    mesh's own hull (a sphere's: 2 mm)."""
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=0.03)  # 2562 vertices
    proud = trimesh.creation.icosphere(subdivisions=1, radius=0.033).vertices
    (fitted,) = R.fit_hulls([proud], np.asarray(mesh.vertices), 0.002)
    assert len(fitted.vertices) <= R.HULL_MAX_VERTICES
    assert np.linalg.norm(fitted.vertices, axis=1).max() <= 0.03 + 1e-9
    # Farthest-first from inside: even a sphere (the worst shape for 64 vertices) within 2 mm.
    probe = trimesh.creation.icosphere(subdivisions=3, radius=1.0).vertices
    reach = (probe @ fitted.vertices.T).max(axis=1)
    assert reach.min() > 0.028


def test_touching_objects_keep_their_skirts():
    """A charger whose surface meets its power strip's (the segmentation splits one TSDF mesh, so
    they share vertices) is touching it, and neither is trimmed; a sponge 5 cm off is not."""
    strip = trimesh.creation.box([0.2, 0.05, 0.035])
    strip.apply_translation([0.5, 0.0, 0.0175])
    charger = trimesh.creation.box([0.04, 0.03, 0.024])
    charger.apply_translation([0.5, 0.0, 0.035 + 0.012])
    sponge = trimesh.creation.box([0.09, 0.055, 0.028])
    sponge.apply_translation([0.5, 0.1, 0.014])
    assert R.touching_objects([strip, charger, sponge], 0.002) == {0, 1}
    assert R.touching_objects([sponge], 0.002) == set()
