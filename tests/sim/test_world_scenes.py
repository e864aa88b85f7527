"""Built-in scenes and random layouts: compile, drive with random commands, no MuJoCo warnings."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from sim import make_world

OBJ = mujoco.mjtObj
NAMED = [
    (OBJ.mjOBJ_BODY, "nbody"),
    (OBJ.mjOBJ_JOINT, "njnt"),
    (OBJ.mjOBJ_GEOM, "ngeom"),
    (OBJ.mjOBJ_SITE, "nsite"),
    (OBJ.mjOBJ_CAMERA, "ncam"),
    (OBJ.mjOBJ_LIGHT, "nlight"),
    (OBJ.mjOBJ_SENSOR, "nsensor"),
    (OBJ.mjOBJ_ACTUATOR, "nu"),
    (OBJ.mjOBJ_MATERIAL, "nmat"),
    (OBJ.mjOBJ_TEXTURE, "ntex"),
]


def drive_randomly(world, steps: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    cfg = world.config
    for k in range(steps):
        v, w = rng.uniform(-1, 1, 2) * (cfg.max_linear_speed, cfg.max_angular_speed)
        world.step(v, w, 0.05)
        if k % 20 == 0:  # the sonar at 10 Hz of control steps
            scan = world.sonar()
            assert np.all(np.isfinite(scan.ranges))
    warnings = {
        mujoco.mjtWarning(i).name: int(x.number)
        for i, x in enumerate(world.data.warning)
        if x.number
    }
    assert warnings == {}, f"MuJoCo warnings in {world.scene_name}: {warnings}"
    assert np.all(np.isfinite(world.data.qpos))


def assert_all_named(model) -> None:
    for objtype, count in NAMED:
        first = 1 if objtype == OBJ.mjOBJ_BODY else 0  # the world body
        for i in range(first, getattr(model, count)):
            assert mujoco.mj_id2name(model, objtype, i), f"unnamed {objtype.name} #{i}"


def test_office_compiles_drives_and_is_named():
    with make_world("office", seed=0) as w:
        assert_all_named(w.model)
        assert w.survey_route() is not None
        occ, _spec = w.ground_truth(0.05)
        assert 0.02 < occ.mean() < 0.5
        drive_randomly(w, 1000, seed=0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_layouts_drive(seed):
    with make_world("random", seed=seed) as w:
        assert w.scene_name == f"random:{seed}"
        assert_all_named(w.model)
        drive_randomly(w, 1000, seed=seed)


@pytest.mark.slow
def test_twenty_random_layouts_drive():
    for seed in range(20):
        with make_world("random", seed=100 + seed) as w:
            assert_all_named(w.model)
            drive_randomly(w, 1000, seed=seed)


def test_random_layout_is_reproducible():
    with make_world("random", seed=5) as a, make_world("random", seed=5) as b:
        np.testing.assert_array_equal(a.ground_truth()[0], b.ground_truth()[0])
        np.testing.assert_array_equal(a.pose(), b.pose())
