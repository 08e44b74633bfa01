"""Prompt template files: skeleton, tags, versions, rendering."""

from __future__ import annotations

import pytest
from fake_vlm import scene

from pwtf.vlm.prompts import SECTIONS, TemplateError, load_template, parse_template, template_names
from pwtf.vlm.request import CALLS, Query, build_messages

EXPECTED_TAGS = {
    "pick_best": ("Best Result",),
    "choose_view": ("Best View",),
    "current_subtask": ("Current Stage",),
    "decompose": ("Sub Goals",),
    "judge_success": ("Satisfied",),
    "confirm_grasp": ("Satisfied",),
    "confirm_release": ("Satisfied",),
    "list_movable_objects": ("Objects", "Targets"),
    "pick_candidate": ("Candidate",),
    "action_subspace": ("Rotation Needed", "Finger Movement Needed", "Keep Gripper Closed"),
}


def test_one_template_per_call():
    assert set(template_names()) == set(CALLS) == set(EXPECTED_TAGS)


@pytest.mark.parametrize("name", sorted(EXPECTED_TAGS))
def test_template_skeleton(name):
    t = load_template(name)
    assert t.name == name and isinstance(t.version, int) and t.version >= 1
    assert t.answer_tags == EXPECTED_TAGS[name]
    positions = [t.body.index(s) for s in SECTIONS]
    assert positions == sorted(positions)


def test_pick_best_labels_and_rendering():
    q = Query("pick_best", "water the plant", "tilt the cup", tuple(scene(i) for i in range(3)))
    (msg,) = build_messages(q)
    texts = [p["text"] for p in msg["content"] if p["type"] == "text"]
    assert texts[1:] == ["future result 1", "future result 2", "future result 3"]
    assert "water the plant" in texts[0] and "tilt the cup" in texts[0] and "from 1 to 3" in texts[0]
    assert [p["type"] for p in msg["content"]][1:] == ["text", "image"] * 3


def test_current_subtask_lists_the_subtasks():
    q = Query("current_subtask", "x", images=(scene(0),), options=("reach", "grasp"))
    text = build_messages(q)[0]["content"][0]["text"]
    assert "1. reach\n2. grasp" in text and "from 1 to 2" in text


GOOD = "name: t\nversion: 2\nanswer_tags: Tag\nimage_label: image {i}\nfields: x\n---\nInput:\n{x}\nInstruction:\ni\nReasoning:\nr\nOutput:\nTag: k\n"


def test_parse_template_good():
    t = parse_template(GOOD, "t")
    assert t.render(x="hello").startswith("Input:\nhello") and t.label(0) == "image 1"
    with pytest.raises(TemplateError, match="missing"):
        t.render()


@pytest.mark.parametrize(
    "text, match",
    [
        (GOOD.replace("---\n", ""), "---"),
        (GOOD.replace("version: 2", "version: two"), "integer"),
        (GOOD.replace("fields: x", "fields: y"), "declares"),
        (GOOD.replace("Reasoning:\n", ""), "sections"),
        (GOOD.replace("Tag: k", "answer k"), "tag"),
        (GOOD.replace("name: t", "name: u"), "declares name"),
        (GOOD.replace("image_label: image {i}\n", ""), "image_label"),
    ],
)
def test_parse_template_rejects(text, match):
    with pytest.raises(TemplateError, match=match):
        parse_template(text, "t")
