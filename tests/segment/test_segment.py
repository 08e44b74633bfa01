"""Segmentation units on small synthetic meshes (fast) and on the cucumber_basket TSDF mesh."""

import dataclasses
import json

import numpy as np
import pytest
import seg_scene
import trimesh
from PIL import Image

from pwtf.io import StageError
from pwtf.segment import SegmentConfig, naming, segment, stage
from pwtf.segment.metrics import segment_metrics
from pwtf.segment.plane import fit_plane
from pwtf.vlm.protocol import CandidatePick, ObjectList

FAST = dict(views=24, width=160, height=120)


def test_plane_from_clutter():
    rng = np.random.default_rng(1)
    table = np.c_[rng.uniform(-0.3, 0.3, (4000, 2)), rng.normal(0.002, 0.0005, 4000)]
    clutter = rng.uniform([-0.1, -0.1, 0.0], [0.1, 0.1, 0.1], (1500, 3))
    plane = fit_plane(np.concatenate([table, clutter]), seed=0)
    assert np.degrees(np.arccos(plane.normal[2])) < 1.0
    assert abs(plane.offset + 0.002) < 0.0005
    assert plane.height(np.array([[0, 0, 0.05]]))[0] == pytest.approx(0.048, abs=1e-3)


def test_box_and_spill_found_and_named_by_points():
    mesh = seg_scene.flat_scene()
    cfg = SegmentConfig(
        movable=["box", "spill"], points={"box": [0.12, -0.06, 0.06], "spill": [0.28, 0.08, 0.0]}, **FAST
    )
    seg = segment(mesh, "wipe the spill", None, cfg)
    kinds = {c.name: c.kind for c in seg.objects}
    assert kinds == {"box": "geometry", "spill": "color"}
    box = seg.object_mesh(0)
    lo, hi = box.bounds
    assert np.allclose(lo[:2], [0.09, -0.09], atol=0.006) and np.allclose(hi, [0.15, -0.03, 0.06], atol=0.006)
    spill = seg.object_mesh(1)
    r = np.linalg.norm(spill.vertices[:, :2] - [0.28, 0.08], axis=1)
    assert r.max() < 0.05 and spill.area > 0.6 * np.pi * 0.04**2  # 4 mm grid, colours smoothed 2 rings
    # The background has a table patch where the box stood.
    bg = seg.background_mesh(cfg)
    under = np.abs(bg.vertices[:, 0] - 0.12) < 0.02
    under &= np.abs(bg.vertices[:, 1] + 0.06) < 0.02
    assert under.sum() > 20 and np.abs(bg.vertices[under, 2]).max() < 1e-3


def test_object_that_cannot_be_found_is_named():
    mesh = seg_scene.flat_scene(spill=False)
    cfg = SegmentConfig(movable=["teapot"], points={"teapot": [0.35, 0.15, 0.05]}, **FAST)
    with pytest.raises(StageError, match="teapot") as exc:
        segment(mesh, "pour tea", None, cfg)
    assert "not found" in str(exc.value)


class StubCritic:
    """Names objects like a VLM would: the cucumber is the greenest crop (test double)."""

    critic_name = "stub"

    def __init__(self, none_for=()):
        self.none_for = none_for
        self.crops = None

    def list_movable_objects(self, instruction, image):
        assert image.ndim == 3 and image.dtype == np.uint8
        return ObjectList(["cucumber"], ["basket"])

    def pick_candidate(self, name, crops):
        self.crops = crops
        if name in self.none_for:
            return CandidatePick(None, reasoning="none of them")
        green = [float(c[..., 1].mean() - c[..., [0, 2]].mean()) for c in crops]
        return CandidatePick(
            int(np.argmax(green) if name == "cucumber" else np.argmin(green)), reasoning="colour"
        )


def test_critic_that_sees_nothing_is_an_error_naming_the_object():
    mesh = seg_scene.flat_scene(spill=False)
    with pytest.raises(StageError, match="'cucumber' was not found"):
        segment(
            mesh, "put the cucumber in the basket", StubCritic(none_for=("cucumber",)), SegmentConfig(**FAST)
        )


def test_empty_mesh_is_a_clear_error(tmp_path):
    path = tmp_path / "scene.ply"
    trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), int)).export(path)
    with pytest.raises(StageError, match="empty") as exc:
        stage.main(path, None, "x", None, tmp_path / "out", SegmentConfig(movable=["a"]))
    assert str(path) in str(exc.value)
    with pytest.raises(StageError, match="missing"):
        stage.main(tmp_path / "nope.ply", None, "x", None, tmp_path / "out")
    assert not (tmp_path / "out").exists()


# ----------------------------------------------------------------------------- cucumber_basket


@pytest.fixture(scope="module")
def cucumber_seg(tmp_path_factory):
    c = seg_scene.cached_segmentation(tmp_path_factory)
    return c["seg"], c["cfg"], c["seconds"]


def test_cucumber_and_basket_segmented(cucumber_seg, cucumber_scene):
    seg, cfg, seconds = cucumber_seg
    assert [(c.name, c.role) for c in seg.objects] == [("cucumber", "movable"), ("basket", "target")]
    metrics = segment_metrics(seg, cucumber_scene["world_json"])
    print(f"\nsegmented surfaces ({seconds:.1f} s, {seg.timings}): {metrics}")
    for name, m in metrics.items():
        # Seen ~1.0 precision; recall 0.90 (cucumber) / 0.73 (basket): the table side is never seen.
        assert m["precision"] > 0.97
        assert m["fscore"] > (0.85 if name == "cucumber" else 0.75)


def test_critic_names_the_crops(cucumber_seg):
    seg, cfg, _ = cucumber_seg
    # copies: the fixture's candidates (and its objects) stay as the stage named them
    candidates = [dataclasses.replace(c, name="", role="") for c in seg.candidates]
    critic = StubCritic()
    how = naming.assign_names(
        [("cucumber", "movable"), ("basket", "target")],
        candidates,
        seg.renders,
        seg.mesh.vertices,
        critic,
        SegmentConfig(),
        {},
    )
    assert len(critic.crops) == len(candidates) and critic.crops[0].shape == (160, 160, 3)
    assert candidates[how["cucumber"]["candidate"]].centroid[2] < 0.03  # the low, green one
    assert how["cucumber"]["how"] == "critic" and how["basket"]["candidate"] != how["cucumber"]["candidate"]


def test_stage_outputs(cucumber_seg, tmp_path):
    seg, cfg, _ = cucumber_seg
    out = stage.write_segmentation(seg, tmp_path / "segment", cfg)
    data = json.loads(out.read_text())
    assert data["schema"] == "pwtf.objects" and [o["name"] for o in data["objects"]] == ["cucumber", "basket"]
    for o in data["objects"]:
        assert (out.parent / o["mesh"]).is_file()
    labels = np.load(out.parent / "labels.npz")
    assert labels["face"].shape == (len(seg.mesh.faces),) and set(np.unique(labels["face"])) == {0, 1, 2}
    img = np.asarray(Image.open(out.parent / "segmentation.png"))
    assert img.ndim == 3 and img.shape[1] == cfg.preview_views * cfg.width
    bg = trimesh.load(out.parent / "background.ply", process=False)
    assert len(bg.faces) > 0.8 * (len(seg.mesh.faces) - (labels["face"] > 0).sum())
    assert json.loads((out.parent / "metrics.json").read_text())["objects"] == 2


def test_keyframe_click_names_the_object(cucumber_seg, cucumber_scene):
    from pwtf import geometry, schemas
    from pwtf.segment.render import MeshRenderer

    seg, _, _ = cucumber_seg
    cams = schemas.load(cucumber_scene["cameras"], schemas.Cameras)
    target = seg.objects[0].centroid + [0, 0, 0.012]  # on the cucumber's top
    for i, f in enumerate(cams.frames):  # noqa: B007 - i is the frame used below
        uv, z = geometry.project(target[None], np.asarray(cams.K), np.asarray(f.c2w))
        if z[0] > 0 and 0 <= uv[0, 0] < cams.width and 0 <= uv[0, 1] < cams.height:
            break
    point = naming.keyframe_point([i, *uv[0]], cams, MeshRenderer(seg.mesh), "cucumber")
    idx, dist = naming.nearest_candidate(point, seg.candidates, seg.mesh.vertices)
    assert idx == seg.objects[0].index and dist < 0.005
    with pytest.raises(StageError, match="does not exist"):
        naming.keyframe_point([999, 1, 1], cams, MeshRenderer(seg.mesh), "cucumber")


def test_segmentation_round_trip(cucumber_seg, tmp_path):
    seg, cfg, _ = cucumber_seg
    out = stage.write_segmentation(seg, tmp_path / "segment", cfg)
    back = stage.load_segmentation(out, seg.mesh)
    assert [(o.name, o.role) for o in back.objects] == [(o.name, o.role) for o in seg.objects]
    assert np.array_equal(back.face_labels, seg.face_labels)
    with pytest.raises(StageError, match="labels are for a mesh"):
        stage.load_segmentation(out, seg_scene.flat_scene())


def test_a_2d_segmenter_plugs_in_as_a_proposer():
    """A stand-in for SAM2: whole-object masks from the rendered colours (the blue box)."""
    from pwtf.segment import proposals

    def blue_things(render, info, cfg, view):
        rgb = render.rgb.astype(int)
        m = (render.face >= 0) & (rgb[..., 2] > rgb[..., 0] + 60)
        return [proposals.Mask(view, "object", m, np.unique(render.face[m]))] if m.sum() > 20 else []

    # No spill: with colour regions on, the red spill is the one other candidate (a 'color' one;
    # an earlier note took it for the blue top).
    mesh = seg_scene.flat_scene(spill=False)
    cfg = SegmentConfig(movable=["box"], points={"box": [0.12, -0.06, 0.06]}, **FAST)
    seg = segment(mesh, "move the box", None, cfg, proposers=[blue_things])
    assert [c.kind for c in seg.candidates] == ["object"]
    lo, hi = seg.object_mesh(0).bounds
    assert np.allclose(hi, [0.15, -0.03, 0.06], atol=0.006)


# ----------------------------------------------------------------------------- noisy TSDF-like table


def _footprint_checks(seg):
    obj = seg.object_mesh(0)
    v = obj.vertices
    inside = ((v[:, 0] - 0.2) / 0.085) ** 2 + (v[:, 1] / 0.026) ** 2 < 1  # the footprint + 1 cm
    w = obj.area_faces[:, None]
    centroid = (obj.triangles_center * w).sum(0) / w.sum()
    return obj.bounds, inside.mean(), centroid


def test_small_object_on_a_bumpy_noisy_table_does_not_leak():
    """A 2.6 cm tall cucumber on a table that bulges +-5 mm with 1.5 mm noise (one connected mesh,
    as TSDF fusion makes it): heights over the local table surface, thresholds raised to the
    measured table noise. Over a single plane (the old behaviour) the cucumber leaks across the
    table's bumps."""
    from pwtf.segment.proposals import MeshInfo

    mesh = seg_scene.bumpy_scene()
    kw = dict(movable=["cucumber"], points={"cucumber": [0.2, 0.0, 0.02]}, **FAST)
    info = MeshInfo(mesh, fit_plane(mesh.vertices), SegmentConfig())
    assert 0.001 < info.noise < 0.0025  # the 1.5 mm noise, plus what the 4 cm cells do not follow
    seg = segment(mesh, "put the cucumber away", None, SegmentConfig(**kw))
    (lo, hi), inside, centroid = _footprint_checks(seg)
    assert inside > 0.97
    assert np.allclose(lo[:2], [0.125, -0.016], atol=0.008) and np.allclose(
        hi[:2], [0.275, 0.016], atol=0.008
    )
    assert np.linalg.norm(centroid[:2] - [0.2, 0.0]) < 0.005
    # One plane and the configured thresholds alone: the candidate grows over the table.
    flat = SegmentConfig(table_cell=0.0, noise_min_height=0.0, noise_grow_height=0.0, **kw)
    (lo, hi), inside, _ = _footprint_checks(segment(mesh, "put the cucumber away", None, flat))
    assert inside < 0.8 and hi[1] - lo[1] > 0.06


def test_a_spill_on_a_textured_table_is_found_by_its_hue():
    """ci clean_up_s4: the tea spill lay under color_threshold table spreads of its textured green
    table in every channel (the texture's bright and dark patches widen the spread), so no colour
    region was proposed and naming failed. Its hue differs: chromaticity finds it, and the table's
    own patches, which change brightness only, are not proposed."""
    mesh = seg_scene.flat_scene(spill=False, box=False)
    v = mesh.vertices
    texture = 60 * np.sin(2 * np.pi * v[:, 0] / 0.06) * np.sin(2 * np.pi * v[:, 1] / 0.06)
    rgb = np.clip(np.array([60.0, 146.0, 112.0]) + texture[:, None], 0, 255)
    spill_at = np.array([0.28, 0.08])
    rgb[np.linalg.norm(v[:, :2] - spill_at, axis=1) < 0.04] = [131, 69, 12]
    mesh.visual.vertex_colors = np.c_[rgb, np.full(len(v), 255)].astype(np.uint8)
    cfg = SegmentConfig(movable=["spill"], points={"spill": [0.28, 0.08, 0.0]}, **FAST)

    seg = segment(mesh, "wipe the spill", None, cfg)
    assert [c.kind for c in seg.objects] == ["color"]
    assert sum(c.kind == "color" for c in seg.candidates) == 1  # the texture makes no region
    spill = seg.object_mesh(0)
    r = np.linalg.norm(spill.vertices[:, :2] - spill_at, axis=1)
    assert r.max() < 0.05 and spill.area > 0.6 * np.pi * 0.04**2

    with pytest.raises(StageError, match="'spill' was not found"):
        segment(mesh, "wipe the spill", None, dataclasses.replace(cfg, color_chroma_threshold=0.0))
