"""Shared fixtures of the env tests: small images and maps keep the suite fast."""

from __future__ import annotations

import pytest

from sonarsift import sim


@pytest.fixture(scope="session")
def small_world() -> sim.WorldConfig:
    """160x120 cameras: SIFT and rendering cost a quarter of the 320x240 default."""
    return sim.WorldConfig(camera_width=160, camera_height=120)


@pytest.fixture(scope="session")
def office_task():
    """The built-in office's own start and goal (``World.default_start/default_goal``)."""
    world = sim.make_world("office")
    try:
        start, goal = world.default_start, world.default_goal
    finally:
        world.close()
    assert start is not None, "the office scene should ship a start"
    assert goal is not None, "the office scene should ship a goal"
    return tuple(float(v) for v in start), tuple(float(v) for v in goal)
