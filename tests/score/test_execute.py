"""Executing episodes in the ground-truth world: verdicts, reasons, input errors, fidelity."""

from __future__ import annotations

import json
import shutil

import pytest
from score_helpers import copy_episode

from pwtf import schemas
from pwtf.io import StageError
from pwtf.schemas import World
from pwtf.score.execute import ScoreConfig, execute_in_world, irreversible_results
from pwtf.score.stage import main
from pwtf.tasks.state import ObjectState, SceneState

FAST = dict(fidelity=False, video=False, preview_size=0)


def test_good_episode_succeeds_in_world(good_out):
    out, m = good_out
    assert json.loads((out / "metrics.json").read_text()) == json.loads(json.dumps(m))
    schemas.check_metrics("score", m)
    assert m["success"] is True and m["reason"] == ""
    assert m["twin_success"] is True and m["episode_success_in_twin"] is True
    assert m["success_step"] == m["steps_executed"] - 1
    assert m["final_progress"] > 0.95
    assert m["rows_executed"] == m["rows_total"] > 0
    assert m["irreversible"] == []
    # Future fidelity: the ground-truth twin predicts the world closely.
    fid = m["fidelity"]
    assert len(fid["per_step"]) == m["steps_executed"]
    assert fid["psnr_mean"] > 30 and fid["iou_mean"] > 0.9
    assert all("keyboard" in s["iou"] for s in fid["per_step"])
    assert (out / "report.html").is_file() and (out / "execution.mp4").stat().st_size > 0


def test_noop_episode_fails_with_reason(spacebar_twin, episodes):
    r = execute_in_world(spacebar_twin[0], episodes["noop"], ScoreConfig(preview_size=0, video=False))
    assert r.success is False and r.twin_success is False
    assert r.reason.startswith("criterion_not_met") and "did not hold in the twin" in r.reason
    assert r.success_step is None and len(r.steps) == 2
    assert r.steps[0].psnr is not None


def test_empty_episode_is_a_recorded_failure(spacebar_twin, episodes, tmp_path):
    m = main(spacebar_twin[0], episodes["empty"], tmp_path / "out", FAST)
    assert m["success"] is False and m["reason"].startswith("empty_trajectory")
    assert m["steps_executed"] == 0 and m["rows_total"] == 0


def test_replay_in_twin_agrees_with_saved_states(spacebar_twin, episodes):
    r = execute_in_world(spacebar_twin[0], episodes["good"], ScoreConfig(twin_source="replay", **FAST))
    assert r.twin_source == "replay" and r.twin_success and r.success
    assert r.twin_final_progress == pytest.approx(r.final_progress, abs=0.05)


def test_wrong_joint_count_is_a_clear_error(spacebar_twin, episodes, tmp_path):
    def drop_joint(t):
        t["targets"] = [row[:6] + row[7:] for row in t["targets"]]
        t["columns"] = t["columns"][:6] + t["columns"][7:]

    ep = copy_episode(episodes["good"], tmp_path / "ep", edit_trajectory=drop_joint)
    with pytest.raises(StageError, match="does not fit the robot: 8 columns"):
        execute_in_world(spacebar_twin[0], ep, ScoreConfig(**FAST))

    def bad_row(t):
        t.pop("columns")
        t["targets"][3] = t["targets"][3] + [0.0]

    ep = copy_episode(episodes["good"], tmp_path / "ep2", edit_trajectory=bad_row)
    with pytest.raises(StageError, match="row 3 has 10 joint values"):
        execute_in_world(spacebar_twin[0], ep, ScoreConfig(**FAST))


def test_out_of_limits_trajectory_is_a_recorded_failure(spacebar_twin, episodes, tmp_path):
    def bend(t):
        t["targets"][10][3] = 0.5  # panda_joint4 lives in [-3.07, -0.07]

    ep = copy_episode(episodes["good"], tmp_path / "ep", edit_trajectory=bend)
    r = execute_in_world(spacebar_twin[0], ep, ScoreConfig(**FAST))
    assert r.success is False and r.rows_executed == 0
    assert r.reason.startswith("trajectory_out_of_limits: row 10: panda_joint4")
    # The twin's verdict is still reported (the planner thought it succeeded).
    assert r.twin_success is True


def test_mismatched_scene_is_a_clear_error(spacebar_twin, episodes, tmp_path):
    world_json = spacebar_twin[0]
    with pytest.raises(StageError, match="episode is of scene 'press_spacebar_0', expected 'other'"):
        execute_in_world(world_json, episodes["good"], ScoreConfig(scene="other", **FAST))

    ep = copy_episode(
        episodes["good"], tmp_path / "ep", edit_episode=lambda e: e.update(scene="cucumber_basket_3")
    )
    with pytest.raises(StageError, match="but the twin is of 'press_spacebar_0'"):
        execute_in_world(world_json, ep, ScoreConfig(**FAST))

    with pytest.raises(StageError, match="no episode.json"):
        execute_in_world(world_json, tmp_path / "nothing", ScoreConfig(**FAST))

    def ep_rows_of_other_episode(t):
        t["plan_step"] = [s + 7 for s in t["plan_step"]]

    ep = copy_episode(episodes["good"], tmp_path / "ep3", edit_trajectory=ep_rows_of_other_episode)
    with pytest.raises(StageError, match="different episodes"):
        execute_in_world(world_json, ep, ScoreConfig(**FAST))


def test_world_of_another_scene_is_a_clear_error(spacebar_twin, episodes, tmp_path):
    data = json.loads(spacebar_twin[0].read_text())
    moved = json.loads(json.dumps(data))
    kb = next(o for o in moved["objects"] if o["name"] == "keyboard")
    kb["pose"]["position"][0] += 0.2
    (tmp_path / "moved").mkdir()
    (tmp_path / "moved" / "world.json").write_text(json.dumps(moved))
    with pytest.raises(StageError, match="another scene: 'keyboard' is 20.0 cm") as err:
        execute_in_world(tmp_path / "moved" / "world.json", episodes["good"], ScoreConfig(**FAST))
    # The same scene with a badly reconstructed object reads the same: the fix says where to look.
    assert "reconstructed that far off" in str(err.value) and "twin_metrics" in str(err.value)

    other = dict(data, task="cucumber_basket", instruction="Put the green cucumber into the basket")
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "world.json").write_text(json.dumps(other))
    with pytest.raises(StageError, match="world.json is of another scene"):
        execute_in_world(tmp_path / "other" / "world.json", episodes["good"], ScoreConfig(**FAST))


def _with_provenance(ep, world_json, **world_edits):
    """Record the plan stage's provenance in a copied episode (after its twin was edited)."""
    from pwtf.plan.provenance import episode_provenance
    from pwtf.schemas import Twin

    world = schemas.load(world_json, World)
    twin = schemas.load(ep / "twin.json", Twin)
    data = json.loads((ep / "episode.json").read_text())
    data["provenance"] = episode_provenance(data["scene"], world_json, world, ep / "twin.json", twin)
    data["provenance"]["world"].update(world_edits)
    (ep / "episode.json").write_text(json.dumps(data))
    return ep


def test_twin_object_far_off_is_still_its_own_scene(spacebar_twin, episodes, tmp_path):
    """Issue 8 (ci unplug_charger_s1): a reconstructed twin whose object sits 6.2 cm from the true one
    (badly reconstructed, or it settled there) is scored, not refused as another scene's: the
    episode's provenance or the scene.json the world belongs to names the scene; object positions
    decide only without either."""
    world_json = spacebar_twin[0]

    def far(twin):
        _as_reconstruction(twin)
        next(o for o in twin["objects"] if o["name"] == "keyboard")["pose"]["position"][0] += 0.062

    bare = copy_episode(episodes["good"], tmp_path / "bare", edit_twin=far)
    with pytest.raises(StageError, match="another scene: 'keyboard' is 6.2 cm"):
        execute_in_world(world_json, bare, ScoreConfig(**FAST))

    ep = _with_provenance(copy_episode(episodes["good"], tmp_path / "ep", edit_twin=far), world_json)
    r = execute_in_world(world_json, ep, ScoreConfig(**FAST))
    assert r.scene_check == "provenance" and r.rows_executed == r.rows_total > 0
    assert r.metrics()["scene_check"] == "provenance"

    # The world.json in its scene folder (data/scenes/<S>/gt/world.json) is named by scene.json.
    scene_dir = tmp_path / "scenes" / "press_spacebar_0"
    shutil.copytree(world_json.parent, scene_dir / "gt")
    manifest = {
        "name": "press_spacebar_0",
        "kind": "synthetic",
        "instruction": "",
        "board": {"inner_cols": 7, "inner_rows": 6, "square_m": 0.05},
        "robot": json.loads(world_json.read_text())["robot"],
        "video": "scan.mp4",
        "ground_truth": "gt",
        "schema": "pwtf.scene",
        "version": 1,
    }
    (scene_dir / "scene.json").write_text(json.dumps(manifest))
    r = execute_in_world(scene_dir / "gt" / "world.json", bare, ScoreConfig(**FAST))
    assert r.scene_check == "scene.json" and r.rows_executed == r.rows_total


def test_world_of_another_scene_is_refused_by_provenance_and_scene_json(spacebar_twin, episodes, tmp_path):
    """An episode that records its world (task, layout seed, hash) or a world.json in another scene's
    folder is refused even where every object is in place; so is a twin other than the one planned in."""
    world_json = spacebar_twin[0]
    ep = _with_provenance(
        copy_episode(episodes["good"], tmp_path / "ep", edit_twin=_as_reconstruction), world_json, seed=3
    )
    with pytest.raises(
        StageError,
        match="it is task 'press_spacebar' layout seed 0, the episode was planned in 'press_spacebar' seed 3",
    ):
        execute_in_world(world_json, ep, ScoreConfig(**FAST))

    other = tmp_path / "scenes" / "press_spacebar_4"
    shutil.copytree(world_json.parent, other / "gt")
    manifest = dict(
        name="press_spacebar_4",
        kind="synthetic",
        instruction="",
        video="scan.mp4",
        board={"inner_cols": 7, "inner_rows": 6, "square_m": 0.05},
        robot=json.loads(world_json.read_text())["robot"],
        ground_truth="gt",
        schema="pwtf.scene",
        version=1,
    )
    (other / "scene.json").write_text(json.dumps(manifest))
    with pytest.raises(
        StageError,
        match="it is the ground truth of 'press_spacebar_4' \\(its scene.json\\), "
        "the episode and the twin are of 'press_spacebar_0'",
    ):
        execute_in_world(other / "gt" / "world.json", episodes["good"], ScoreConfig(**FAST))

    ep = _with_provenance(copy_episode(episodes["good"], tmp_path / "ep2"), world_json)
    twin = json.loads((ep / "twin.json").read_text())
    twin["objects"][0]["mass"] *= 2
    (ep / "twin.json").write_text(json.dumps(twin))
    with pytest.raises(StageError, match="planned in another twin.json"):
        execute_in_world(world_json, ep, ScoreConfig(**FAST))


def test_position_check_needs_half_of_the_objects_in_place(spacebar_twin):
    """The last resort (no provenance, no scene.json): one object of two far off is reconstruction
    error; both far off is another layout."""
    import copy

    from pwtf.schemas import Episode, Twin
    from pwtf.score.execute import identify_scene

    world = schemas.load(spacebar_twin[0], World)
    twin = schemas.load(spacebar_twin[1], Twin)
    kb_w = next(o for o in world.objects if o.name == "keyboard")
    kb_t = next(o for o in twin.objects if o.name == "keyboard")
    cup_w, cup_t = copy.deepcopy(kb_w), copy.deepcopy(kb_t)
    cup_w.name = cup_t.name = "cup"
    cup_w.pose.position[1] += 0.2
    cup_t.pose.position[1] += 0.2
    world.objects.append(cup_w)
    twin.objects.append(cup_t)
    names = {"keyboard": "keyboard", "cup": "cup"}
    ep = Episode(scene="", method="", critic="", instruction="", seed=0, steps=[])
    cfg = ScoreConfig()
    kb_t.pose.position[0] += 0.062
    assert identify_scene(spacebar_twin[0], world, ep, twin, names, cfg) == "positions"
    cup_t.pose.position[0] -= 0.08
    with pytest.raises(StageError, match="'cup' is 8.0 cm, 'keyboard' is 6.2 cm .*0 of 2 objects"):
        identify_scene(spacebar_twin[0], world, ep, twin, names, cfg)


def test_missing_twin_is_a_clear_error(spacebar_twin, episodes, tmp_path):
    ep = tmp_path / "ep"
    shutil.copytree(episodes["good"], ep)
    (ep / "twin.json").unlink()
    with pytest.raises(StageError, match="twin the episode was planned in is missing"):
        execute_in_world(spacebar_twin[0], ep, ScoreConfig(**FAST))


def test_objects_off_the_table_are_irreversible(spacebar_twin):
    world = schemas.load(spacebar_twin[0], World)
    kb = next(o for o in world.objects if o.name == "keyboard")
    ok = SceneState(objects={"keyboard": ObjectState(kb.pose.position, kb.pose.quaternion)})
    assert irreversible_results(ok, world, 0.03) == []
    fallen = SceneState(objects={"keyboard": ObjectState([0.9, 0.2, -0.4], [0, 0, 0, 1])})
    (msg,) = irreversible_results(fallen, world, 0.03)
    assert msg.startswith("irreversible: 'keyboard' fell below the table top")
    off = SceneState(objects={"keyboard": ObjectState([1.2, 0.0, 0.01], [0, 0, 0, 1])})
    assert "knocked off the table" in irreversible_results(off, world, 0.03)[0]


def test_config_rejects_unknown_keys():
    with pytest.raises(StageError, match="unknown score config keys"):
        ScoreConfig.from_dict({"grasp_forse": 3})


def _as_reconstruction(twin):
    twin["source"] = "reconstruction"


def test_twin_success_can_fail_in_the_world(spacebar_twin, episodes, tmp_path):
    """The keyboard 3 cm off where a reconstructed twin has it (a pose error within the scene-match
    tolerance): pressed in the twin, not in the 'real' world."""
    src = spacebar_twin[0].parent
    world_dir = tmp_path / "world"
    shutil.copytree(src, world_dir)
    data = json.loads((world_dir / "world.json").read_text())
    kb = next(o for o in data["objects"] if o["name"] == "keyboard")
    kb["pose"]["position"][1] += 0.03
    (world_dir / "world.json").write_text(json.dumps(data))
    ep = copy_episode(episodes["good"], tmp_path / "ep", edit_twin=_as_reconstruction)
    r = execute_in_world(world_dir / "world.json", ep, ScoreConfig(fidelity=False, video=False))
    assert r.twin_success and not r.success
    assert r.reason.startswith("criterion_not_met") and "it held in the twin" in r.reason


def test_stale_ground_truth_twin_is_a_clear_error(spacebar_twin, episodes, tmp_path):
    """Issue 8 (cucumber_basket_s0): a ground-truth twin exported from an older world.json (its
    object 1 cm or 20 degrees away from the world's) is refused, not planned and scored as if it
    were the world's twin."""
    import numpy as np
    import pybullet as p

    def shift(twin):
        kb = next(o for o in twin["objects"] if o["name"] == "keyboard")
        kb["pose"]["position"][0] += 0.01

    ep = copy_episode(episodes["good"], tmp_path / "ep", edit_twin=shift)
    with pytest.raises(
        StageError, match="ground-truth twin was not exported from this world.json: 'keyboard' is 10.0 mm"
    ):
        execute_in_world(spacebar_twin[0], ep, ScoreConfig(**FAST))

    def turn(twin):
        kb = next(o for o in twin["objects"] if o["name"] == "keyboard")
        q = np.asarray(kb["pose"]["quaternion"], float)
        _, kb["pose"]["quaternion"] = p.multiplyTransforms(
            [0, 0, 0], p.getQuaternionFromEuler([0, 0, np.radians(20)]), [0, 0, 0], q.tolist()
        )

    ep = copy_episode(episodes["good"], tmp_path / "ep2", edit_twin=turn)
    with pytest.raises(StageError, match="'keyboard' is 0.0 mm and 20.0 deg"):
        execute_in_world(spacebar_twin[0], ep, ScoreConfig(**FAST))
    # The same offset in a reconstructed twin is reconstruction error, judged as a trial.
    ep = copy_episode(
        episodes["good"], tmp_path / "ep3", edit_twin=lambda t: (shift(t), _as_reconstruction(t))
    )
    assert execute_in_world(spacebar_twin[0], ep, ScoreConfig(**FAST)).steps


def test_closing_fingers_stop_at_the_force_threshold(tmp_path_factory):
    """The real gripper's grasp: close until the force threshold, then hold and lift."""
    import numpy as np
    import pybullet as p

    from pwtf.score.execute import Replayer
    from pwtf.sim.robot import ARM, FINGER_OPEN, down_quat
    from pwtf.synth import world as W
    from pwtf.tasks.state import capture
    from pwtf.twin.fixtures import cached_gt_twin

    world_json, _ = cached_gt_twin("cucumber_basket", 0, tmp_path_factory)
    cid = W.new_client()
    try:
        lw = W.build_world(world_json, cid, robot=True)
        W.settle(lw)
        c = capture(lw).objects["cucumber"]
        yaw = p.getEulerFromQuaternion(c.quaternion)[2]
        quat = down_quat(yaw)
        z = max(c.position[2], 0.018)
        q = lw.robot.ik((c.position[0], c.position[1], z), quat)
        for j in ARM:  # test setup only: put the open gripper around the cucumber
            p.resetJointState(lw.robot.body, j, q[j], physicsClientId=cid)
        cfg = ScoreConfig(grasp_force=15.0)
        rep = Replayer(lw, cfg, force_stop=True)
        for _ in range(20):
            rep.step(np.r_[q, FINGER_OPEN, FINGER_OPEN], 0)
        for _ in range(120):
            rep.step(np.r_[q, 0.0, 0.0], 1)
        assert len(rep.grasps) == 1 and rep.grasps[0]["force"] >= cfg.grasp_detect * 15.0
        assert max(rep._finger_contact_force()) < 1.2 * 15.0  # capped at the grasp force
        assert 0.02 < rep.grasps[0]["width"] < 0.05  # stopped on the cucumber, not closed
        q_up = lw.robot.ik((c.position[0], c.position[1], z + 0.1), quat, q_start=q)
        for s in np.linspace(0, 1, 240):
            rep.step(np.r_[q + (q_up - q) * s, 0.0, 0.0], 2)
        assert capture(lw).objects["cucumber"].position[2] > c.position[2] + 0.06
        assert lw.robot.grasped() == lw.bodies["cucumber"]
    finally:
        p.disconnect(cid)


def test_pipeline_layout_finds_twin_method_and_stage_metrics(spacebar_twin, episodes, tmp_path):
    """data/episodes/<scene>/<method>/ + data/twin_gt/<scene>/: the twin, the method and the other
    stages' metrics are found from the folders."""
    scene = "press_spacebar_0"
    data = tmp_path / "data"
    ep = data / "episodes" / scene / "full"
    shutil.copytree(episodes["good"], ep)
    (ep / "twin.json").unlink()
    shutil.copytree(spacebar_twin[1].parent, data / "twin_gt" / scene)
    (data / "poses" / scene).mkdir(parents=True)
    (data / "poses" / scene / "metrics.json").write_text(json.dumps({"registered": 29, "total": 30}))
    out = data / "score" / scene / "full"
    m = main(spacebar_twin[0], ep, out, {"video": False, "report": {"max_bytes": 5_000_000}}, scene=scene)
    assert m["method"] == "full" and m["success"] is True
    html = (out / "report.html").read_text()
    assert "<th>registered</th><td>29</td>" in html and "no splat metrics.json" in html
    with pytest.raises(StageError, match="score.twin must be one of"):
        execute_in_world(spacebar_twin[0], ep, ScoreConfig(twin="gt", **FAST))
    with pytest.raises(StageError, match="twin the episode was planned in is missing"):
        execute_in_world(spacebar_twin[0], ep, ScoreConfig(twin="reconstruction", **FAST))


def test_a_crashing_trial_is_a_recorded_failure(spacebar_twin, episodes, monkeypatch):
    from pwtf.score import execute as E

    def boom(self, row, step_index):
        raise RuntimeError("simulator lost")

    monkeypatch.setattr(E.Replayer, "step", boom)
    r = execute_in_world(spacebar_twin[0], episodes["good"], ScoreConfig(**FAST))
    assert r.success is False and r.reason == "execution_error: RuntimeError: simulator lost"
    schemas.check_metrics("score", r.metrics())


def test_scripted_pick_and_place_in_world(tmp_path_factory, tmp_path):
    """cucumber_basket: a grasp (stopped at the force threshold) carried into the basket in both
    worlds; the carried cucumber's masks drift apart between twin and world (IoU < 1)."""
    from pwtf.score.scripted import cucumber_basket_policy, scripted_episode
    from pwtf.tasks import get_task
    from pwtf.twin.fixtures import cached_gt_twin

    world_json, twin_json = cached_gt_twin("cucumber_basket", 0, tmp_path_factory)
    world = schemas.load(world_json, World)
    task = get_task(world.task)
    ep = scripted_episode(
        twin_json,
        tmp_path / "ep",
        cucumber_basket_policy(world),
        instruction=world.instruction,
        max_steps=30,
        success=lambda s: task.success(s, world.goal),
    )
    assert ep.success_in_twin
    cfg = ScoreConfig(twin_json=str(twin_json), video=False, preview_size=0, fidelity_size=64)
    r = execute_in_world(world_json, tmp_path / "ep", cfg)
    assert r.success and r.twin_success, r.reason
    assert len(r.grasps) == 1 and r.grasps[0]["force"] >= cfg.grasp_detect * r.gripper["grasp_force"]
    ious = [s.iou["cucumber"] for s in r.steps if s.iou.get("cucumber") is not None]
    assert ious[0] > 0.95 and min(ious) < 0.99
