"""Strict answer-tag parsers: accepted forms and garbage."""

from __future__ import annotations

import pytest

from pwtf.vlm import parsers
from pwtf.vlm.parsers import ParseError

GARBAGE = [
    None,
    "",
    "   ",
    "I cannot decide.",
    "Best result is probably the second",
    "\x00\x01\ufffd",
    "{json: 1}",
]


@pytest.mark.parametrize(
    "text, k",
    [
        ("Best Result: 3", 2),
        ("Reasoning...\nBest Result: 1", 0),
        ("**Best Result:** 5", 4),
        ("best result: 2.", 1),
        ("Best Result: future result 4", 3),
        ("Best Result: 2\nafter thinking again\nBest Result: 3", 2),  # the last tag wins
        ("## Best Result: 1", 0),
    ],
)
def test_index_accepts(text, k):
    assert parsers.parse_index(text, "Best Result", 5, "future result") == k


@pytest.mark.parametrize(
    "text",
    GARBAGE + ["Best Result: 0", "Best Result: 6", "Best Result: 2 or 3", "Best Result: two", "Best Result:"],
)
def test_index_rejects(text):
    with pytest.raises(ParseError, match="Best Result"):
        parsers.parse_index(text, "Best Result", 5)


def test_optional_index():
    assert parsers.parse_optional_index("Candidate: none", "Candidate", 3) is None
    assert parsers.parse_optional_index("Candidate: 3", "Candidate", 3) == 2
    assert parsers.parse_optional_index("Candidate: candidate 1", "Candidate", 3, "candidate") == 0
    for bad in GARBAGE + ["Candidate: 4", "Candidate: maybe"]:
        with pytest.raises(ParseError, match="none"):
            parsers.parse_optional_index(bad, "Candidate", 3)


@pytest.mark.parametrize(
    "text, value", [("Satisfied: Yes", True), ("satisfied: no.", False), ("**Satisfied**: YES", True)]
)
def test_yes_no_accepts(text, value):
    assert parsers.parse_yes_no(text, "Satisfied") is value


@pytest.mark.parametrize("text", GARBAGE + ["Satisfied: maybe", "Satisfied: Yes and No", "Satisfied: 1"])
def test_yes_no_rejects(text):
    with pytest.raises(ParseError, match="Satisfied"):
        parsers.parse_yes_no(text, "Satisfied")


VIEWS = ["front", "left", "right", "top"]


@pytest.mark.parametrize(
    "text, name",
    [("Best View: left", "left"), ("Best View: Top view", "top"), ("best view: RIGHT.", "right")],
)
def test_view_accepts(text, name):
    assert parsers.parse_view(text, "Best View", VIEWS, forbidden="front") == name


@pytest.mark.parametrize("text", GARBAGE + ["Best View: back", "Best View: left or right", "Best View: 2"])
def test_view_rejects(text):
    with pytest.raises(ParseError):
        parsers.parse_view(text, "Best View", VIEWS)


def test_view_rejects_the_forbidden_one():
    with pytest.raises(ParseError, match="previous step"):
        parsers.parse_view("Best View: front", "Best View", VIEWS, forbidden="front")


def test_names():
    assert parsers.parse_names("Objects: cup, plant pot", "Objects") == ["cup", "plant pot"]
    assert parsers.parse_names("Objects: none", "Objects") == []
    assert parsers.parse_names("Objects: 'drum stick'; Drum stick", "Objects") == ["drum stick"]
    for bad in GARBAGE + ["Objects: cup,, pot", "Objects: 123"]:
        with pytest.raises(ParseError, match="Objects"):
            parsers.parse_names(bad, "Objects")


@pytest.mark.parametrize(
    "text",
    [
        "Sub Goals: 1. reach the cup 2. grasp the cup 3. tilt it over the pot",
        "Plan first.\nSub Goals:\n1. reach the cup\n2. grasp the cup\n3. tilt it over the pot.",
        "**Sub Goals:** 1) reach the cup 2) grasp the cup 3) tilt it over the pot",
    ],
)
def test_subgoals_accepts(text):
    assert parsers.parse_subgoals(text) == ["reach the cup", "grasp the cup", "tilt it over the pot"]


@pytest.mark.parametrize(
    "text",
    GARBAGE
    + [
        "Sub Goals: reach the cup, grasp it",
        "Sub Goals: 1. reach 3. grasp",
        "Sub Goals: 2. reach 3. grasp",
        "Sub Goals:",
        "Sub Goals: first 1. reach",
    ],
)
def test_subgoals_rejects(text):
    with pytest.raises(ParseError, match="Sub Goals"):
        parsers.parse_subgoals(text)


def test_subgoals_end_at_trailing_prose():
    text = "Sub Goals:\n1. reach the cup\n2. grasp it\n\nThis completes the task."
    assert parsers.parse_subgoals(text) == ["reach the cup", "grasp it"]
    assert parsers.parse_subgoals("Sub Goals: 1. reach\nDone.") == ["reach"]


def test_subgoal_keeps_numbers_inside_steps():
    assert parsers.parse_subgoals("Sub Goals: 1. move 10 cm left 2. press key 5") == [
        "move 10 cm left",
        "press key 5",
    ]
