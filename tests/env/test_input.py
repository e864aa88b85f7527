"""Bad reset options, seeds and actions: a ValueError naming the problem, and nothing lost."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from numpy.testing import assert_array_equal
from scipy import ndimage

from sonarsift import sim


def make(env_id="sonarsift/OfficeNav-v0", **kwargs):
    kwargs.setdefault("use_sift", False)
    return gym.make(env_id, **kwargs)


@pytest.fixture(scope="module")
def office_env():
    env = make()
    env.reset(seed=0)
    yield env
    env.close()


BAD_OPTIONS = [
    # (options, message pattern)
    ([("start", (1.0, 1.0, 0.0))], "options must be a dict"),
    ("start", "options must be a dict"),
    ({"gaol": (1.0, 1.0)}, "unknown reset option.*'gaol'"),
    ({1: (1.0, 1.0)}, "unknown reset option"),
    ({"start": {"x": 1}}, r"options\['start'\] must be \(x, y, theta\)"),
    ({"start": (1.0, 2.0)}, r"options\['start'\].*shape \(2,\)"),
    ({"start": (1.0, 2.0, 0.0, 0.0)}, r"options\['start'\].*shape \(4,\)"),
    ({"start": [[1.0, 2.0, 0.0]]}, r"options\['start'\].*shape \(1, 3\)"),
    ({"start": 1.5}, r"options\['start'\].*shape \(\)"),
    ({"start": "home"}, r"options\['start'\] 'home'.*'default'"),
    ({"start": b"abc"}, r"options\['start'\]"),
    ({"start": (np.nan, 2.0, 0.0)}, r"options\['start'\].*finite"),
    ({"start": (1.0, np.inf, 0.0)}, r"options\['start'\].*finite"),
    ({"start": (1.0, 2.0, -np.inf)}, r"options\['start'\].*finite"),
    ({"start": (1.0, 2.0, 1j)}, r"options\['start'\].*complex"),
    ({"start": (True, 2.0, 0.0)}, r"options\['start'\].*booleans"),
    ({"start": np.array([True, False, True])}, r"options\['start'\].*bool"),
    ({"start": ("1", 2.0, 0.0)}, r"options\['start'\].*dtype"),
    ({"start": (1.0, None, 0.0)}, r"options\['start'\].*dtype object"),
    ({"start": (1.0, [2.0], 0.0)}, r"options\['start'\]"),  # ragged
    ({"start": (10**400, 2.0, 0.0)}, r"options\['start'\]"),  # too big for a float
    ({"goal": 5.0}, r"options\['goal'\] must be \(x, y\)"),
    ({"goal": {"x": 1.0, "y": 2.0}}, r"options\['goal'\]"),
    ({"goal": np.array([1.0, 2.0], complex)}, r"options\['goal'\].*complex"),
    ({"goal": np.array(["a", "b"])}, r"options\['goal'\]"),
    ({"goal": (1e3, 1e3)}, r"options\['goal'\] \(1000.000, 1000.000\) is outside the map"),
    ({"goal": (-1e308, 0.0)}, r"options\['goal'\].*outside the map"),
    ({"start": (-50.0, 2.0, 0.0)}, r"options\['start'\].*outside the map"),
]


@pytest.mark.parametrize(("options", "match"), BAD_OPTIONS)
def test_bad_options_are_value_errors_naming_the_option(office_env, options, match):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # e.g. a ComplexWarning instead of the error
        with pytest.raises(ValueError, match=match):
            office_env.reset(options=options)


@pytest.mark.parametrize("seed", [-1, 1.5, "0", True, [0]])
def test_bad_seeds_are_value_errors(office_env, seed):
    with pytest.raises(ValueError, match="seed must be None or an integer >= 0"):
        office_env.reset(seed=seed)


def test_numpy_integer_seed_is_the_same_as_int():
    env = make()
    obs_a, _ = env.reset(seed=np.int64(4))
    obs_b, _ = env.reset(seed=4)
    assert_array_equal(obs_a["pose"], obs_b["pose"])
    env.close()


def _wall_point(env) -> tuple[float, float]:
    """A point deep inside an obstacle of the ground truth."""
    base = env.unwrapped
    r, c = np.argwhere(ndimage.binary_erosion(base.ground_truth, iterations=2))[0]
    return tuple(float(v) for v in base.map_spec.cell_to_world(r, c))


def test_points_inside_obstacles_are_refused(office_env, office_task):
    start, _ = office_task
    wall = _wall_point(office_env)
    with pytest.raises(ValueError, match=r"options\['goal'\] .* is inside an obstacle"):
        office_env.reset(options={"start": start, "goal": wall})
    with pytest.raises(ValueError, match=r"options\['start'\] .* is inside an obstacle"):
        office_env.reset(options={"start": (*wall, 0.0)})
    # robot_radius (the circumscribed radius, ~0.3 m): a cell 0.15 m from a wall is too close
    base = office_env.unwrapped
    truth, spec = base.ground_truth, base.map_spec
    clearance = ndimage.distance_transform_edt(~truth) * spec.resolution
    r, c = np.argwhere(~truth & (clearance <= 0.2))[0]
    near = tuple(float(v) for v in spec.cell_to_world(r, c))
    with pytest.raises(ValueError, match=r"options\['goal'\] .* m from an obstacle"):
        office_env.reset(options={"goal": near})


def test_default_for_a_scene_without_one_is_refused(tmp_path):
    path = tmp_path / "room.xml"
    path.write_text(
        '<mujoco><worldbody><geom name="floor" type="plane" size="3 3 0.05" pos="3 3 0"/>'
        '<geom name="box" type="box" pos="3 3 0.5" size="0.3 0.3 0.5"/></worldbody></mujoco>'
    )
    env = sim.OfficeNavEnv(str(path), use_sift=False)
    env.reset(seed=0)  # drawn start and goal are fine
    with pytest.raises(ValueError, match=r"options\['start'\] 'default': this scene defines no"):
        env.reset(options={"start": "default"})
    with pytest.raises(ValueError, match=r"options\['goal'\] 'default': this scene defines no"):
        env.reset(options={"goal": "default"})
    env.close()


BAD_ACTIONS = [
    np.zeros(3),
    np.zeros((2, 1)),
    np.zeros((1, 2)),
    0.5,
    [],
    [np.nan, 0.0],
    [0.0, np.inf],
    [1 + 1j, 0.0],
    np.array([0.5, 0.0], complex),
    ["a", "b"],
    "ab",
    [True, False],
    np.array([True, False]),
    None,
    {"v": 1.0, "w": 0.0},
    [0.1, None],
    [[0.1], 0.2],
    np.array([0.1, 0.2], object),
]


@pytest.mark.parametrize("action", BAD_ACTIONS, ids=repr)
def test_bad_actions_are_value_errors_and_change_nothing(office_env, action):
    base = office_env.unwrapped
    pose = base.pose()
    time = base.world.time
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=r"action must be \(v, omega\), 2 finite real"):
            office_env.step(action)
    assert_array_equal(base.pose(), pose)
    assert base.world.time == time


def test_numeric_actions_of_any_real_dtype_are_accepted_and_clipped():
    # The same command as float64, float32, float16-exact values, ints and a list;
    # values beyond [-1, 1] are clipped to it.
    commands = [np.array([1.0, -0.5]), np.array([1.0, -0.5], np.float32),
                np.array([1.0, -0.5], np.float16), [1.0, -0.5], np.array([3.0, -0.5])]
    poses = []
    for command in commands:
        env = make()
        env.reset(seed=2)
        env.step(command)
        poses.append(env.unwrapped.pose())
        env.close()
    for pose in poses[1:]:
        assert_array_equal(pose, poses[0])
    env = make()
    env.reset(seed=2)
    env.step(np.array([1, 0], np.int64))  # integers are numbers too
    env.close()


def _episode(env, actions):
    out = []
    for action in actions:
        obs, reward, *_ = env.step(action)
        out.append((obs, reward))
    return out


def _assert_same(run_a, run_b):
    for (obs_a, rew_a), (obs_b, rew_b) in zip(run_a, run_b, strict=True):
        assert rew_a == rew_b
        for key in obs_a:
            assert_array_equal(obs_a[key], obs_b[key], err_msg=key)


def _touching_start(env) -> tuple[float, float, float]:
    """A start whose cell passes robot_radius=0's clearance check but where the chassis
    overlaps an obstacle: the World's contact check is what refuses it."""
    base = env.unwrapped
    truth, spec = base.ground_truth, base.map_spec
    clearance = ndimage.distance_transform_edt(~truth) * spec.resolution
    r, c = np.argwhere(~truth & (clearance <= 0.1))[0]
    x, y = spec.cell_to_world(r, c)
    return float(x), float(y), 0.0


@pytest.mark.parametrize("env_id", ["sonarsift/OfficeNav-v0", "sonarsift/RandomOfficeNav-v0"])
def test_refused_reset_leaves_the_episode_and_the_generator_as_they_were(env_id):
    # Twin envs, same seeds and actions; one of them is refused resets midway
    # (bad options, a goal in a wall, a start the World finds touching a wall).
    # Both must then go on bit for bit alike, through the next unseeded reset too.
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (8, 2))
    a, b = make(env_id, robot_radius=0.0), make(env_id, robot_radius=0.0)
    a.reset(seed=5)
    b.reset(seed=5)
    _assert_same(_episode(a, actions[:4]), _episode(b, actions[:4]))
    world = b.unwrapped.world
    touching = _touching_start(b)
    refused = [
        ({"start": "nowhere"}, r"options\['start'\] 'nowhere'"),
        ({"goal": _wall_point(b)}, r"options\['goal'\] .* inside an obstacle"),
        ({"start": touching}, r"options\['start'\] refused: .* puts the robot inside"),
    ]
    for options, match in refused:
        with pytest.raises(ValueError, match=match):
            b.reset(options=options)
    with pytest.raises(ValueError, match="seed"):
        b.reset(seed=-3)
    assert b.unwrapped.world is world
    _assert_same(_episode(a, actions[4:]), _episode(b, actions[4:]))
    obs_a, _ = a.reset()
    obs_b, _ = b.reset()
    assert_array_equal(obs_a["pose"], obs_b["pose"])
    _assert_same(_episode(a, actions), _episode(b, actions))
    a.close()
    b.close()


def test_unknown_sonar_model_is_refused_and_both_models_map():
    from sonarsift.sim.env import OfficeNavEnv

    with pytest.raises(ValueError, match="sonar_model must be one of paper, calibrated"):
        OfficeNavEnv(sonar_model="learned")
    maps = {}
    for model in ("paper", "calibrated"):
        env = OfficeNavEnv(sonar_model=model, use_sift=False, map_resolution=0.05)
        env.reset(seed=0)
        for _ in range(3):
            env.step(np.zeros(2, np.float32))
        maps[model] = env.mapper.layer("bayes_sonar").copy()
        env.close()
    # Same readings (same seed, the robot standing still), different evidence.
    assert not np.array_equal(maps["paper"], maps["calibrated"])
