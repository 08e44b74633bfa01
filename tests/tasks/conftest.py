"""Shared fixtures of the task tests."""

import pybullet as p
import pytest

from pwtf.synth import world as W


@pytest.fixture
def client():
    """A fresh pybullet DIRECT client, disconnected after the test."""
    cid = W.new_client()
    yield cid
    p.disconnect(cid)
