"""A click that no candidate lies near grows one over the mesh above the table (bounded), and a
click on bare table stays a clear error."""

import numpy as np
import pytest
from heightfield_mesh import heightfield_mesh

from pwtf.io import StageError
from pwtf.segment import SegmentConfig, proposals, segment

FAST = dict(views=24, width=160, height=120)
TALL = (0.05, 0.13, -0.04, 0.04, 0.08)  # x0, x1, y0, y1, height: a tall box
LOW = (0.22, 0.27, -0.015, 0.015, 0.014)  # a low flat object (a coaster, a lying cucumber's top)
LOW_CLICK = [0.245, 0.0, 0.007]  # its centre, as the synthetic scenes' clicks are


def tall_only(r, info, cfg, view):
    """A 2-D segmenter that sees only the tall box (as one that misses flat objects would): masks
    of the pixels seeing faces 2 cm above the table, kind 'object'."""
    hit = r.face >= 0
    sel = hit & (info.face_height[np.maximum(r.face, 0)] > 0.02)
    return (
        [proposals.Mask(view, "object", sel, np.unique(r.face[sel]))] if sel.sum() >= cfg.min_mask_px else []
    )


def _inside(v, block, margin=0.004):
    x0, x1, y0, y1, _ = block
    return (
        (v[:, 0] > x0 - margin) & (v[:, 0] < x1 + margin) & (v[:, 1] > y0 - margin) & (v[:, 1] < y1 + margin)
    )


@pytest.fixture(scope="module")
def mesh():
    return heightfield_mesh([TALL, LOW], size=(0.32, 0.2), grey=True)


def test_a_low_object_no_candidate_covers_is_grown_from_its_click(mesh):
    kw = dict(
        movable=["coaster"], targets=["box"], points={"coaster": LOW_CLICK, "box": [0.09, 0.0, 0.04]}, **FAST
    )
    # Without growing (the old behaviour) the coaster is not found: the only candidate is the box.
    with pytest.raises(StageError, match="'coaster' was not found"):
        segment(
            mesh,
            "put the coaster by the box",
            None,
            SegmentConfig(point_grow=False, **kw),
            proposers=[tall_only],
        )
    with pytest.warns(UserWarning, match="grew one"):
        seg = segment(mesh, "put the coaster by the box", None, SegmentConfig(**kw), proposers=[tall_only])
    coaster, box = (seg.object_mesh(k).vertices for k in range(2))
    assert _inside(coaster, LOW).all() and coaster[:, 2].max() == pytest.approx(0.014)
    top = np.abs(mesh.vertices[:, 2] - 0.014) < 1e-6
    assert (np.abs(coaster[:, 2] - 0.014) < 1e-6).sum() == top.sum() > 200  # all of its top
    assert _inside(box, TALL, 0.008).all() and not _inside(box, LOW, 0.02).any()
    how = seg.naming["coaster"]
    assert how["how"] == "point" and how["grown"]["from"] == "click"
    assert how["grown"]["faces"] == len(seg.objects[0].faces) and seg.objects[0].kind == "grown"
    assert how["grown"]["nearest_candidate_m"] > 0.05 and not how["grown"]["reached_radius"]
    assert "grown" not in seg.naming["box"]
    # The growth keeps within point_grow_radius of the click.
    with pytest.warns(UserWarning, match="grew one"):
        small = segment(
            mesh,
            "x",
            None,
            SegmentConfig(point_grow_radius=0.02, **{**kw, "targets": []}),
            proposers=[tall_only],
        )
    v = small.object_mesh(0).vertices
    assert np.linalg.norm(v - LOW_CLICK, axis=1).max() <= 0.02 + 0.004  # a face's far vertex
    assert small.naming["coaster"]["grown"]["reached_radius"]


def test_a_click_on_bare_table_is_still_a_clear_error(mesh):
    kw = dict(movable=["coaster"], points={"coaster": [0.2, 0.075, 0.0]}, **FAST)  # 6 cm from both blocks
    with pytest.raises(StageError, match="'coaster' was not found") as exc:
        segment(mesh, "x", None, SegmentConfig(**kw))
    assert "bare table" in str(exc.value) and "nearest" in str(exc.value)
    with pytest.raises(StageError, match="'coaster' was not found.*bare table"):
        segment(mesh, "x", None, SegmentConfig(**kw), proposers=[tall_only])


def test_what_grows_from_a_click_must_pass_the_candidate_size_filters(mesh):
    kw = dict(movable=["coaster"], points={"coaster": LOW_CLICK}, **FAST)
    with pytest.raises(StageError, match="too small"):
        segment(mesh, "x", None, SegmentConfig(min_candidate_faces=10_000, **kw), proposers=[tall_only])


def _basket(gap: bool, floor: float = 0.006):
    """A 22 x 17 cm basket (1 cm walls, 5 cm tall) whose floor stands ``floor`` over the table; with
    ``gap`` the wall has a notch at floor level with a ramp down to the table outside (a TSDF hole
    at a wall's foot), which joins the floor to the table."""
    blocks = [(0.1, 0.32, -0.085, 0.085, 0.05), (0.11, 0.31, -0.075, 0.075, floor)]
    if gap:
        blocks.append((0.1, 0.11, -0.006, 0.006, floor))
        for k in range(1, int(round(floor / 0.001))):  # 1 mm down per 2.5 mm grid step
            x1 = 0.1 - 0.0025 * (k - 1) - 1e-6
            blocks.append((x1 - 0.0025 + 2e-6, x1, -0.006, 0.006, floor - 0.001 * k))
    mesh = heightfield_mesh(blocks, size=(0.42, 0.3), grey=True)
    v = mesh.vertices
    is_floor = (np.abs(v[:, 2] - floor) < 1e-6) & (v[:, 0] > 0.12) & (v[:, 0] < 0.3)
    return mesh, is_floor


def test_a_basket_whose_floor_leaks_into_the_table_gets_its_floor_back():
    """Default cucumber_basket_s0 (at 879208f): the floor joined the table through a gap in the
    wall, the local table surface was fitted onto it, and the basket candidate was its walls alone,
    6.8 cm from the click in its middle. Named by its footprint, it gets its floor back."""
    kw = dict(movable=["basket"], points={"basket": [0.21, 0.0, 0.025]}, **FAST)
    closed, closed_floor = _basket(gap=False)
    seg = segment(closed, "x", None, SegmentConfig(point_grow=False, **kw))  # walled off: grown into it
    assert (seg.vertex_labels == 1)[closed_floor].all() and "enclosed" not in seg.naming["basket"]
    mesh, is_floor = _basket(gap=True)
    walls = segment(mesh, "x", None, SegmentConfig(point_grow=False, **kw))  # named by its footprint
    assert walls.naming["basket"]["distance_m"] == 0.0
    assert (walls.vertex_labels == 1)[is_floor].mean() < 0.3  # most of the floor is table (0.14)
    with pytest.warns(UserWarning, match="its floor added"):
        seg = segment(mesh, "x", None, SegmentConfig(**kw))
    how = seg.naming["basket"]["enclosed"]
    assert how["floor_faces"] > 0 and how["nearest_vertex_m"] == pytest.approx(0.068, abs=2e-3)
    labelled = seg.vertex_labels == 1
    assert labelled[is_floor].all()  # all of the floor
    v = mesh.vertices
    assert not (labelled & ((v[:, 0] < 0.095) | (v[:, 0] > 0.325) | (np.abs(v[:, 1]) > 0.09))).any()


def test_a_solid_object_named_by_its_footprint_gets_no_floor(mesh):
    """The tall box clicked at its centre (4 cm from every vertex) is named by its footprint as
    before, and, its top lying over the click, is left as it was."""
    kw = dict(movable=["box"], points={"box": [0.09, 0.0, 0.04]}, **FAST)
    old = segment(mesh, "x", None, SegmentConfig(point_grow=False, **kw))
    new = segment(mesh, "x", None, SegmentConfig(**kw))
    assert old.naming["box"]["distance_m"] == 0.0 and "enclosed" not in new.naming["box"]
    assert np.array_equal(old.face_labels, new.face_labels)
