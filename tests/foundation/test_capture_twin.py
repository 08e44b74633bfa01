"""No ground truth inside segment and twin: the same scene declared as a user capture (its ground
truth removed, scene.json without it) gives the same twin; only the metrics differ. Real DVC runs
in a temporary repository (twin_pipeline.py); the moved-object check renders the twin's Gaussians
against the ground-truth world with one object moved by a known pose."""

import json
import shutil

import numpy as np
import pytest
import yaml
from twin_pipeline import REPO, SCENE, as_capture, dvc, handmade_project, ran, twin_files, twin_project

GT_MARKERS = ("/gt", "data/scenes/${item}")


def test_dvc_yaml_gives_segment_and_twin_no_ground_truth():
    stages = yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"]
    for name in ("segment", "twin"):
        deps = [str(d) for d in stages[name]["do"]["deps"]]
        scene_deps = [d for d in deps if d.startswith("data/scenes/")]
        assert scene_deps == ["data/scenes/${item}/scene.json"], (name, deps)
        assert not [d for d in deps if "/gt" in d or d.startswith("data/twin_gt")], (name, deps)
        assert not [
            d
            for d in deps
            if d.startswith(("data/mesh/${item}", "data/splat/${item}")) and not d.endswith((".ply",))
        ], (name, deps)  # the mesh/splat metrics read ground truth
    metric_deps = stages["twin_metrics"]["do"]["deps"]
    assert "data/scenes/${item}" in metric_deps and "data/twin/${item}" in metric_deps


def _same_twin_without_ground_truth(root, tmp_path):
    """Copy the project, declare its scene a capture, re-run segment and twin alone (the mesh,
    splats and cameras stay): the twin's files are byte-identical, twin_metrics refuses."""
    before = twin_files(root / "data" / "twin" / SCENE)
    assert "twin.json" in before and any(k.endswith(".urdf") for k in before)
    metrics = json.loads((root / "data" / "twin_metrics" / SCENE / "metrics.json").read_text())
    copy = tmp_path / "capture"
    shutil.copytree(root, copy, symlinks=True)
    as_capture(copy)
    assert not (copy / "data" / "scenes" / SCENE / "gt").exists()
    out = dvc(copy, "repro", "-s", f"segment@{SCENE}") + dvc(copy, "repro", "-s", f"twin@{SCENE}")
    assert ran(out) == [f"segment@{SCENE}", f"twin@{SCENE}"]  # scene.json changed: both re-ran
    after = twin_files(copy / "data" / "twin" / SCENE)
    assert sorted(after) == sorted(before)
    differ = [k for k in before if before[k] != after[k]]
    assert differ == [], f"the twin changed without ground truth: {differ}"
    seg_a = json.loads((root / "data" / "segment" / SCENE / "objects.json").read_text())
    seg_b = json.loads((copy / "data" / "segment" / SCENE / "objects.json").read_text())
    assert seg_a == seg_b
    # Only the metrics differ: there is nothing to compare the capture's twin with.
    fail = dvc(copy, "repro", "-s", f"twin_metrics@{SCENE}", check=False)
    assert "is a capture" in fail and "twin_metrics" in fail
    return metrics


def test_handmade_inputs_same_twin_without_ground_truth(tmp_path, tmp_path_factory):
    root, out = handmade_project(tmp_path_factory)
    assert ran(out) == sorted(f"{s}@{SCENE}" for s in ("segment", "twin", "twin_metrics", "twin_gt"))
    metrics = _same_twin_without_ground_truth(root, tmp_path)
    objs = metrics["objects"]
    assert set(objs) == {"cucumber", "basket"}
    # A true-depth TSDF mesh: the cucumber's closed mesh is close to the true one.
    assert objs["cucumber"]["fscore_5mm"] > 0.6, objs["cucumber"]
    naming = json.loads((root / "data" / "twin" / SCENE / "metrics.json").read_text())["naming"]
    assert {n: h["how"] for n, h in naming.items()} == {"cucumber": "point", "basket": "point"}
    assert all(h["critic_declined"] for h in naming.values())  # the oracle critic has no eyes


@pytest.mark.slow
def test_real_chain_same_twin_without_ground_truth(tmp_path, tmp_path_factory):
    """scan -> poses -> splat -> mesh -> segment -> twin in the ci profile (minutes)."""
    root, out = twin_project(tmp_path_factory)
    assert {f"splat@{SCENE}", f"mesh@{SCENE}", f"segment@{SCENE}", f"twin@{SCENE}"} <= set(ran(out))
    metrics = _same_twin_without_ground_truth(root, tmp_path)
    print("\nci-profile twin metrics:", json.dumps(metrics["targets"], indent=1))
    # Measured 0.31 (ci: 24 frames, 160 px splats; the cucumber is barely 2.6 cm tall in the
    # mesh): the chain and the naming are under test here, the targets on the default profile.
    assert metrics["objects"]["cucumber"]["fscore_5mm"] > 0.2


# ----------------------------------------------------------------------------- moved object


def moved_object_psnr(root, name: str, move, twin_move=None) -> dict:
    """Move ``name`` by the rigid transform ``move`` (4x4, table frame) in the twin (its Gaussians)
    and in the ground-truth world (pybullet, true textures); PSNR of the twin's render against the
    ground-truth render within the moved object's true mask, from the scan's keyframe cameras."""
    import pybullet as p
    from scipy.spatial.transform import Rotation

    from pwtf import schemas
    from pwtf.synth import world as W
    from pwtf.twin.pictures import compose_gaussians, pose_matrix, pybullet_rgb, scaled_camera, splat_rgb

    twin_json = root / "data" / "twin" / SCENE / "twin.json"
    twin = schemas.load(twin_json, schemas.Twin)
    obj = next(o for o in twin.objects if o.name == name)
    T_twin = (move if twin_move is None else twin_move) @ pose_matrix(obj.pose.position, obj.pose.quaternion)
    gauss = compose_gaussians(twin_json, {name: T_twin})
    world_json = root / "data" / "scenes" / SCENE / "gt" / "world.json"
    world = schemas.load(world_json, schemas.World)
    cams = schemas.load(root / "data" / "poses" / SCENE / "cameras.json", schemas.Cameras)
    cid = W.new_client()
    try:
        lw = W.build_world(world, cid, robot=False, base_dir=world_json.parent)
        body = lw.bodies[name]
        pos, quat = p.getBasePositionAndOrientation(body, physicsClientId=cid)
        T = move @ pose_matrix(pos, quat)
        q = Rotation.from_matrix(T[:3, :3]).as_quat().tolist()  # xyzw, as pybullet
        p.resetBasePositionAndOrientation(body, T[:3, 3].tolist(), q, physicsClientId=cid)
        sq_err, count, rows = 0.0, 0, []
        for i in np.linspace(0, len(cams.frames), 4, endpoint=False).astype(int):
            K, w, h = scaled_camera(cams.K, cams.width, cams.height, 240)
            c2w = np.asarray(cams.frames[i].c2w, float)
            gt_rgb, seg = pybullet_rgb(cid, K, c2w, w, h, segmentation=True)
            mask = (seg & ((1 << 24) - 1)) == body
            if mask.sum() < 50:
                continue
            tw_rgb = splat_rgb(gauss, K, c2w, w, h)
            d = gt_rgb[mask].astype(float) - tw_rgb[mask].astype(float)
            sq_err += float((d**2).sum())
            count += d.size
            rows.append(
                np.concatenate([gt_rgb, tw_rgb, (mask[..., None] * 255).repeat(3, 2).astype(np.uint8)], 1)
            )
    finally:
        p.disconnect(cid)
    mse = sq_err / max(count, 1)
    return {"psnr": float(10 * np.log10(255.0**2 / max(mse, 1e-9))), "pixels": count // 3, "rows": rows}


def _move(dx, dy, yaw_deg, about):
    c, s = np.cos(np.radians(yaw_deg)), np.sin(np.radians(yaw_deg))
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(about) - R @ np.asarray(about) + [dx, dy, 0.0]
    return T


def _check_moved(root, floor, tmp_path):
    from pwtf import schemas

    twin = schemas.load(root / "data" / "twin" / SCENE / "twin.json", schemas.Twin)
    about = next(o for o in twin.objects if o.name == "cucumber").pose.position
    move = _move(-0.06, 0.04, 30.0, about)
    moved = moved_object_psnr(root, "cucumber", move)
    still = moved_object_psnr(root, "cucumber", np.eye(4))
    # The ground-truth cucumber moved, the twin's left in place: the check must be able to fail.
    forgot = moved_object_psnr(root, "cucumber", move, twin_move=np.eye(4))
    assert forgot["psnr"] < moved["psnr"] - 3.0, (forgot["psnr"], moved["psnr"])
    from PIL import Image

    Image.fromarray(np.concatenate(moved["rows"], 0)).save(tmp_path / "moved.png")
    print(
        f"\nmoved cucumber: PSNR {moved['psnr']:.2f} dB over {moved['pixels']} px (unmoved {still['psnr']:.2f}, "
        f"twin not moved {forgot['psnr']:.2f})"
    )
    assert moved["pixels"] > 500
    assert moved["psnr"] >= floor, moved["psnr"]
    return moved, still


def moved_splat_psnr(root, name: str, move, twin_move=None) -> dict:
    """The handmade scene's "true" appearance is its input Gaussians, with the true owner of each
    (tests/segment/seg_scene.py): move the true object's Gaussians by ``move`` and the twin's
    object by ``twin_move`` (default the same), PSNR of the twin's render within the moved
    object's mask (where its true Gaussians cover a pixel), from the keyframe cameras."""
    import sys

    import torch

    from pwtf import schemas
    from pwtf.splat.ply import read_ply
    from pwtf.splat.render import render
    from pwtf.twin.pictures import compose_gaussians, pose_matrix, scaled_camera, splat_rgb

    sys.path.insert(0, str(REPO / "tests" / "segment"))
    import seg_scene

    world_json = root / "data" / "scenes" / SCENE / "gt" / "world.json"
    _, owner = seg_scene.surface_gaussians(world_json, ["cucumber", "basket"])
    k = 1 + ["cucumber", "basket"].index(name)
    g = read_ply(root / "data" / "splat" / SCENE / "gaussians.ply")
    sel = torch.as_tensor(np.asarray(owner) == k)
    truth = g.transformed(move, mask=sel)
    alone = truth.select(sel)
    twin_json = root / "data" / "twin" / SCENE / "twin.json"
    obj = next(o for o in schemas.load(twin_json, schemas.Twin).objects if o.name == name)
    T = (move if twin_move is None else twin_move) @ pose_matrix(obj.pose.position, obj.pose.quaternion)
    twin_g = compose_gaussians(twin_json, {name: T})
    cams = schemas.load(root / "data" / "poses" / SCENE / "cameras.json", schemas.Cameras)
    sq, count = 0.0, 0
    for i in np.linspace(0, len(cams.frames), 4, endpoint=False).astype(int):
        K, w, h = scaled_camera(cams.K, cams.width, cams.height, 240)
        c2w = np.asarray(cams.frames[i].c2w, float)
        mask = render(alone, K, c2w, w, h, backend="numba").alpha.numpy() > 0.5
        a, b = splat_rgb(truth, K, c2w, w, h), splat_rgb(twin_g, K, c2w, w, h)
        d = a[mask].astype(float) - b[mask].astype(float)
        sq, count = sq + float((d**2).sum()), count + d.size
    mse = sq / max(count, 1)
    return {"psnr": float(10 * np.log10(255.0**2 / max(mse, 1e-9))), "pixels": count // 3}


def test_moved_object_matches_ground_truth_handmade(tmp_path_factory):
    """Anchoring and object frames: the twin's cucumber, moved by a known pose, renders like the
    scene's own cucumber Gaussians moved by the same pose (true-surface stand-ins for splats)."""
    from pwtf import schemas

    root, _ = handmade_project(tmp_path_factory)
    twin = schemas.load(root / "data" / "twin" / SCENE / "twin.json", schemas.Twin)
    about = next(o for o in twin.objects if o.name == "cucumber").pose.position
    move = _move(-0.06, 0.04, 30.0, about)
    moved = moved_splat_psnr(root, "cucumber", move)
    forgot = moved_splat_psnr(root, "cucumber", move, twin_move=np.eye(4))
    print(
        f"\nhandmade moved cucumber: PSNR {moved['psnr']:.2f} dB over {moved['pixels']} px "
        f"(twin not moved {forgot['psnr']:.2f})"
    )
    assert moved["pixels"] > 500
    assert moved["psnr"] >= 28.0, moved  # measured 33.8 dB (twin not moved: 13.6)
    assert forgot["psnr"] < moved["psnr"] - 3.0, (forgot, moved)


@pytest.mark.slow
def test_moved_object_matches_ground_truth_real_splat(tmp_path, tmp_path_factory):
    root, _ = twin_project(tmp_path_factory)
    _check_moved(root, 14.0, tmp_path)  # measured 16.2 dB (unmoved 19.9, twin not moved 7.6)
