"""Built-in scenes and random layouts: compile, drive with random commands, no MuJoCo warnings."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from scipy import ndimage

from sonarsift.sim import SCENE_FAMILIES, make_world, robot_geometry

#: Radius of the disk the robot sweeps when it turns in place, metres.
ROBOT_RADIUS = robot_geometry().circumscribed_radius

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


def assert_free_space_connected(world) -> None:
    """Flood-fill World.ground_truth's free space, grown by the robot: one region, start in it."""
    occ, spec = world.ground_truth(0.05)
    r = round(ROBOT_RADIUS / spec.resolution)
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    blocked = ndimage.binary_dilation(occ, structure=xx**2 + yy**2 <= r * r)
    labels, n = ndimage.label(~blocked)  # 4-connected flood fill
    sizes = np.bincount(labels.ravel())[1:].tolist()
    assert n == 1, f"{world.scene_name}: free space for the robot has {n} regions, sizes {sizes}"
    x, y, _ = world.start
    assert labels[spec.world_to_cell(x, y)] == 1, f"{world.scene_name}: start cell is blocked"


def test_office_free_space_is_connected():
    with make_world("office") as w:
        assert_free_space_connected(w)


def test_twenty_random_layouts_drive_and_are_connected():
    for seed in range(20):
        with make_world("random", seed=seed) as w:
            assert w.scene_name == f"random:{seed}"
            assert_all_named(w.model)
            assert_free_space_connected(w)
            drive_randomly(w, 1000, seed=seed)


@pytest.mark.parametrize("family", [f for f in SCENE_FAMILIES if f != "random"])
def test_every_family_drives_and_is_connected(family):
    for seed in range(2):
        with make_world(family, seed=seed) as w:
            assert w.scene_name == f"{family}:{seed}"
            assert_all_named(w.model)
            assert_free_space_connected(w)
            drive_randomly(w, 1000, seed=seed)


def test_random_layout_is_reproducible():
    with make_world("random", seed=5) as a, make_world("random", seed=5) as b:
        np.testing.assert_array_equal(a.ground_truth()[0], b.ground_truth()[0])
        np.testing.assert_array_equal(a.pose(), b.pose())


def test_flood_fill_sees_a_wall_that_splits_the_floor(tmp_path):
    # Control for the check above: a wall across the whole floor leaves two regions.
    path = tmp_path / "split.xml"
    path.write_text(
        '<mujoco><worldbody><light name="l" pos="0 0 5" dir="0 0 -1" directional="true"/>'
        '<geom name="floor" type="plane" size="3 2 0.05" pos="3 2 0"/>'
        '<geom name="wall" type="box" pos="3 2 0.5" size="0.05 2 0.5"/></worldbody></mujoco>'
    )
    with make_world(path, start=(1.0, 2.0, 0.0)) as w:
        with pytest.raises(AssertionError, match="2 regions"):
            assert_free_space_connected(w)
