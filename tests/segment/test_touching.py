"""Touching objects that geometry proposes as one candidate are split between their clicks, and a
coloured spill is proposed although the chessboard's grey squares make more colour regions."""

import numpy as np
import pytest
import trimesh
from heightfield_mesh import heightfield_mesh

from pwtf.io import StageError
from pwtf.segment import SegmentConfig, segment

FAST = dict(views=24, width=160, height=120)
STRIP = (0.08, 0.15, -0.04, 0.04, 0.02)  # x0, x1, y0, y1, height: a low block (a power strip)
PLUG = (0.15, 0.19, -0.02, 0.02, 0.05)  # a taller block pushed against its side (a charger)


def _heightfield(blocks) -> trimesh.Trimesh:
    return heightfield_mesh(blocks, grey=True)


def _inside(v, block, margin=0.004):
    x0, x1, y0, y1, _ = block
    return (
        (v[:, 0] > x0 - margin) & (v[:, 0] < x1 + margin) & (v[:, 1] > y0 - margin) & (v[:, 1] < y1 + margin)
    )


def test_a_charger_against_its_power_strip_is_split_between_the_two_clicks():
    mesh = _heightfield([STRIP, PLUG])
    points = {"charger": [0.17, 0.0, 0.05], "power_strip": [0.11, 0.0, 0.02]}
    kw = dict(movable=["charger"], targets=["power_strip"], points=points, **FAST)
    with pytest.warns(UserWarning, match="split"):
        seg = segment(mesh, "unplug the charger", None, SegmentConfig(**kw))
    charger, strip = (seg.object_mesh(k).vertices for k in range(2))
    assert _inside(charger, PLUG).mean() > 0.9 and charger[:, 2].max() > 0.045
    assert _inside(strip, STRIP, 0.008).mean() > 0.93  # the strip and the table skirt at its foot (0.945)
    assert not (_inside(strip, PLUG, -0.003) & (strip[:, 2] > 0.03)).any()  # none of the plug's top
    plug_top = (_inside(mesh.vertices, PLUG, -0.003) & (mesh.vertices[:, 2] > 0.04)).sum()
    assert (charger[:, 2] > 0.04).sum() > 0.5 * plug_top
    # without the split both names land on the one candidate
    with pytest.raises(StageError, match="same candidate"):
        segment(mesh, "unplug the charger", None, SegmentConfig(split_touching=False, **kw))


def test_a_brown_spill_is_proposed_beside_many_grey_board_squares():
    """Six black and white squares (a chessboard corner) are larger colour regions than the brown
    spill (25 vs 20 cm^2); with four colour candidates kept, grey regions used to crowd the spill
    out (the spill and squares also fell into one colour track before, of which only the largest
    connected part was kept)."""
    mesh = _heightfield([(0.2, 0.24, 0.02, 0.06, 0.03)])
    v = mesh.vertices
    rgb = np.asarray(mesh.visual.vertex_colors).copy()
    for k in range(6):  # 5 cm squares, alternately black and white, with table between them
        x0, y0 = 0.01 + 0.055 * (k % 3), -0.095 + 0.055 * (k // 3)
        sq = (v[:, 0] > x0) & (v[:, 0] < x0 + 0.05) & (v[:, 1] > y0) & (v[:, 1] < y0 + 0.05)
        rgb[sq, :3] = 20 if k % 2 else 235
    spill = np.linalg.norm(v[:, :2] - [0.26, -0.05], axis=1) < 0.025  # 20 cm^2
    rgb[spill, :3] = [140, 70, 20]
    mesh.visual.vertex_colors = rgb
    kw = dict(
        movable=["box"], targets=["spill"], points={"box": [0.22, 0.04, 0.03], "spill": [0.26, -0.05, 0.0]}
    )
    seg = segment(mesh, "wipe the spill", None, SegmentConfig(**kw, **FAST))
    assert seg.objects[1].kind == "color"
    got = seg.object_mesh(1).vertices
    assert np.linalg.norm(got[:, :2] - [0.26, -0.05], axis=1).max() < 0.032
    with pytest.raises(StageError, match="spill"):  # grey regions first, by area: no spill
        segment(mesh, "wipe the spill", None, SegmentConfig(color_min_chroma=0.0, **kw, **FAST))


def test_a_thin_drum_stick_survives_mask_erosion():
    """A 14 mm stick lying on the table is ~3 px wide in these orbit views: eroded by 2 px its masks
    vanish from every view and it was never proposed (lowest_tune / play_drum); thin masks now
    vote uneroded."""
    stick = (0.05, 0.25, -0.007, 0.007, 0.014)
    mesh = _heightfield([stick])
    cfg = SegmentConfig(movable=["drum_stick"], points={"drum_stick": [0.15, 0.0, 0.014]}, **FAST)
    seg = segment(mesh, "hit the drum", None, cfg)
    v = seg.object_mesh(0).vertices
    assert _inside(v, stick).mean() > 0.95
    assert np.ptp(v[:, 0]) > 0.15  # the whole stick, not a piece of it
    # (A check that min_mask_px = 0 loses the stick as the old code did was removed: at this
    # resolution the eroded masks keep enough pixels, so it did not reproduce the old failure.)


def test_a_raised_flat_top_is_no_spill_and_stays_with_its_object():
    """A 12 x 9.6 cm tray 8 mm tall lies within the table surface's 12 mm band, so the local table
    surface is fitted onto its top: its blue top used to become a 'color' (spill) candidate and
    the object only its rim. A colour region standing above the table around it now joins the
    object it borders; the red spill on the table stays a colour candidate."""
    tray = (0.05, 0.17, -0.07, 0.026, 0.008)
    mesh = _heightfield([tray])
    v = mesh.vertices
    rgb = np.asarray(mesh.visual.vertex_colors).copy()
    top = v[:, 2] > 0.008 - 1e-4
    rgb[top, :3] = [40, 60, 200]
    spill = np.linalg.norm(v[:, :2] - [0.24, 0.04], axis=1) < 0.03
    rgb[spill, :3] = [200, 40, 30]
    mesh.visual.vertex_colors = rgb
    kw = dict(
        movable=["tray"], targets=["spill"], points={"tray": [0.11, -0.02, 0.008], "spill": [0.24, 0.04, 0.0]}
    )
    seg = segment(mesh, "wipe the spill", None, SegmentConfig(**kw, **FAST))
    assert [c.kind for c in seg.objects] == ["geometry", "color"]
    tray_v = np.zeros(len(v), bool)
    tray_v[seg.objects[0].vertices] = True
    assert tray_v[top].mean() > 0.95  # the whole top belongs to the tray (1.0; the old code 0.59)
    assert not any(c.kind == "color" and _inside(v[c.vertices], tray).mean() > 0.5 for c in seg.candidates)
    got = v[seg.objects[1].vertices]
    assert np.linalg.norm(got[:, :2] - [0.24, 0.04], axis=1).max() < 0.036
    # Without the check (the old behaviour) the top is a colour candidate and the tray its rim.
    old = segment(mesh, "wipe the spill", None, SegmentConfig(color_ring=0.0, **kw, **FAST))
    assert any(c.kind == "color" and _inside(v[c.vertices], tray).mean() > 0.9 for c in old.candidates)
    old_v = np.zeros(len(v), bool)
    old_v[old.objects[0].vertices] = True
    assert old_v[top].mean() < 0.7
