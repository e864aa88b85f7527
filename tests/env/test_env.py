"""OfficeNavEnv against Gymnasium's API, its own contract and independent geometry."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from numpy.testing import assert_array_equal
from scipy import ndimage

from sonarsift import planner, sim
from sonarsift.sim import mapview

IDS = ["sonarsift/OfficeNav-v0", "sonarsift/RandomOfficeNav-v0"]


def make(env_id="sonarsift/OfficeNav-v0", **kwargs):
    kwargs.setdefault("world_config", sim.WorldConfig(camera_width=160, camera_height=120))
    return gym.make(env_id, **kwargs)


# ----------------------------------------------------------------- registry


def test_ids_registered_without_a_time_limit_wrapper():
    # The env truncates by its own rule (docs/env.md); make(max_episode_steps=)
    # still adds Gymnasium's TimeLimit.
    for env_id in IDS:
        spec = gym.spec(env_id)
        assert spec.max_episode_steps is None
        assert spec.entry_point == "sonarsift.sim.env:OfficeNavEnv"
        assert spec.vector_entry_point == "sonarsift.sim.vector:make_vector_env"
    assert "OfficeNavEnv" in sim.__all__
    assert "PotentialFieldPolicy" in sim.__all__


def test_constructor_builds_no_world():
    # No MuJoCo model and above all no GL context before reset(): a fork-based
    # vector env builds a dummy env in the parent process.
    env = make(use_sift=True, camera_obs=True)
    assert env.unwrapped.world is None
    env.close()


# ---------------------------------------------------------------- check_env


@pytest.mark.gl
@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("fusion_method", ["bayes", "ds"])
def test_check_env_no_warnings(env_id, fusion_method, small_world):
    # SIFT every 3rd step keeps both paths (with and without a stereo frame) in the check.
    env = gym.make(env_id, fusion=fusion_method, world_config=small_world, stereo_every=3,
                   render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    env.close()


# ---------------------------------------------------------------- determinism


def _rollout(seed, steps=50, **kwargs):
    """``steps`` env steps from ``reset(seed)``; a finished episode is reset (unseeded) and
    the run goes on, so every step counts; the maps of each finished episode are kept."""
    env = make(**kwargs)
    rng = np.random.default_rng(1234)  # the same actions for every rollout
    obs, _ = env.reset(seed=seed)
    observations, rewards, maps = [obs], [], {}
    for t in range(steps):
        obs, reward, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 2))
        observations.append(obs)
        rewards.append(reward)
        if terminated or truncated:
            maps.update({f"{t}/{k}": v for k, v in env.unwrapped.mapper.maps().items()})
            obs, _ = env.reset()
            observations.append(obs)
    maps.update(env.unwrapped.mapper.maps())
    env.close()
    assert len(rewards) == steps
    return observations, np.array(rewards), maps


NOISY = {"range_sigma_rel": 0.03, "dropout_prob": 0.05, "specular_prob": 0.2}


@pytest.mark.gl
def test_same_seed_same_everything_with_noise_and_sift():
    kwargs = {"use_sift": True, "stereo_every": 10, **NOISY}
    obs_a, rew_a, maps_a = _rollout(7, **kwargs)
    obs_b, rew_b, maps_b = _rollout(7, **kwargs)
    assert len(obs_a) == len(obs_b) > 1
    for oa, ob in zip(obs_a, obs_b, strict=True):
        for key in oa:
            assert_array_equal(oa[key], ob[key], err_msg=key)
    assert_array_equal(rew_a, rew_b)
    assert maps_a.keys() == maps_b.keys()
    for key in maps_a:
        assert_array_equal(maps_a[key], maps_b[key], err_msg=key)


def test_different_seeds_differ():
    obs_a, rew_a, maps_a = _rollout(1, steps=5, use_sift=False)
    obs_b, rew_b, maps_b = _rollout(2, steps=5, use_sift=False)
    assert not np.array_equal(obs_a[0]["pose"], obs_b[0]["pose"])
    assert not np.array_equal(obs_a[-1]["map"], obs_b[-1]["map"])
    assert not np.array_equal(rew_a, rew_b)
    assert not np.array_equal(maps_a["bayes_fused"], maps_b["bayes_fused"])
    assert not np.array_equal(maps_a["ds_fused"], maps_b["ds_fused"])


def test_noise_is_seeded_by_reset_when_world_is_reused():
    # The office World is reused across resets; its noise must restart from the seed.
    env = make(use_sift=False, **NOISY)
    start = (2.0, 2.0, 0.0)
    first = None
    try:
        obs, _ = env.reset(seed=3)
        start = tuple(float(v) for v in obs["pose"])
        obs_1, _ = env.reset(seed=3, options={"start": start, "goal": "default"})
        seq_1 = [env.step(np.array([0.2, 0.1]))[0]["sonar"] for _ in range(5)]
        env.reset(seed=4)
        obs_2, _ = env.reset(seed=3, options={"start": start, "goal": "default"})
        seq_2 = [env.step(np.array([0.2, 0.1]))[0]["sonar"] for _ in range(5)]
        first = obs_1["sonar"]
        assert_array_equal(obs_1["sonar"], obs_2["sonar"])
        assert_array_equal(np.array(seq_1), np.array(seq_2))
        # and with other seeds the noise differs
        obs_3, _ = env.reset(seed=5, options={"start": start, "goal": "default"})
        assert not np.array_equal(obs_3["sonar"], first)
    finally:
        env.close()


# ---------------------------------------------------------------- spaces


@pytest.mark.gl
@pytest.mark.parametrize("camera_obs", [False, True])
def test_observations_finite_and_declared(camera_obs):
    env = make(camera_obs=camera_obs, use_sift=camera_obs, stereo_every=2, map_size=48)
    space = env.observation_space
    expected = {"sonar", "pose", "goal", "map"} | ({"left", "right"} if camera_obs else set())
    assert set(space.spaces) == expected
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(6):
        for key, sub in space.spaces.items():
            value = obs[key]
            assert isinstance(value, np.ndarray), key
            assert value.dtype == sub.dtype, key
            assert value.shape == sub.shape, key
            assert np.all(np.isfinite(value)), key
        assert obs in space
        obs, *_ = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
    if camera_obs:
        assert obs["left"].shape == (120, 160, 3)
        assert obs["left"].std() > 0  # a real image, not a blank buffer
    env.close()


def test_pose_and_goal_observation_geometry():
    env = make(use_sift=False)
    obs, info = env.reset(seed=11)
    base = env.unwrapped
    x, y, th = base.pose()
    gx, gy = base.goal
    assert_array_equal(obs["pose"], np.array([x, y, th], np.float32))
    # Goal in the robot frame, by rotating the world offset by -θ.
    rel = np.array([[math.cos(th), math.sin(th)], [-math.sin(th), math.cos(th)]]) @ [gx - x, gy - y]
    np.testing.assert_allclose(obs["goal"], rel, atol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(obs["goal"]), info["distance"], rtol=1e-5)
    env.close()


def test_map_crop_matches_independent_interpolation():
    env = make(use_sift=False, map_size=33)
    obs, _ = env.reset(seed=5)
    for _ in range(8):  # some map content and a non-trivial heading
        obs, *_ = env.step(np.array([0.3, 0.8]))
    base = env.unwrapped
    grid = np.asarray(base.current_map(), dtype=np.float64)
    spec = base.map_spec
    x, y, th = base.pose()
    n = 33
    half = (n - 1) / 2
    i, j = np.mgrid[0:n, 0:n]
    a = (j - half) * spec.resolution  # forward
    b = (i - half) * spec.resolution  # left
    wx = x + math.cos(th) * a - math.sin(th) * b
    wy = y + math.sin(th) * a + math.cos(th) * b
    col = (wx - spec.origin[0]) / spec.resolution - 0.5
    row = (wy - spec.origin[1]) / spec.resolution - 0.5
    want = ndimage.map_coordinates(grid, [row, col], order=1, mode="constant", cval=0.5)
    # Away from the map border, where cv2 and scipy treat the edge the same.
    inner = (row > 1) & (row < grid.shape[0] - 2) & (col > 1) & (col < grid.shape[1] - 2)
    np.testing.assert_allclose(obs["map"][inner], want[inner], atol=2e-3)
    # The robot's own cell is at the centre of the crop and has been seen free.
    assert obs["map"][16, 16] < 0.5
    env.close()


@pytest.mark.parametrize("fusion_method", ["bayes", "ds"])
@pytest.mark.parametrize("use_sift", [False, pytest.param(True, marks=pytest.mark.gl)])
def test_current_map_is_the_mappers_fused_map_and_windows_match(fusion_method, use_sift):
    # The env fuses only the crop's window each step; it must be bit-identical
    # to the Mapper's own fused map (BetP for DS), window or whole grid.
    env = make(fusion=fusion_method, use_sift=use_sift, stereo_every=2)
    env.reset(seed=3)
    for _ in range(12):
        env.step(np.array([0.4, 0.6]))
    base = env.unwrapped
    want = base.mapper.maps()[f"{fusion_method}_fused"]
    assert_array_equal(base.current_map(), want)
    rows, cols = slice(7, 41), slice(20, 77)
    assert_array_equal(base.map_window(rows, cols), want[rows, cols])
    env.close()


# ---------------------------------------------------------------- rewards


def test_reward_parts_sum_and_progress_is_distance_decrease():
    env = make(use_sift=False, time_penalty=0.05, progress_weight=2.0)
    env.reset(seed=2)
    base = env.unwrapped
    goal = base.goal
    d_prev = float(np.hypot(*(goal - base.pose()[:2])))
    for _ in range(10):
        _, reward, terminated, _, info = env.step(np.array([0.5, 0.0]))
        parts = info["reward_parts"]
        assert set(parts) == {"progress", "goal_bonus", "collision", "time"}
        assert reward == pytest.approx(sum(parts.values()))
        d = float(np.hypot(*(goal - base.pose()[:2])))
        assert parts["progress"] == pytest.approx(2.0 * (d_prev - d), abs=1e-9)
        assert parts["time"] == -0.05
        d_prev = d
        if terminated:
            break
    env.close()


def test_collision_terminates_with_penalty():
    env = make(use_sift=False, collision_penalty=7.0)
    env.reset(seed=0)
    for _ in range(400):  # drive straight until something is hit
        _, _reward, terminated, truncated, info = env.step(np.array([1.0, 0.0]))
        if terminated or truncated:
            break
    assert terminated
    assert info["collision"]
    assert not info["success"]
    assert info["reward_parts"]["collision"] == -7.0
    assert "metrics" in info  # metrics come at the episode's end
    for name in ("bayes_fused", "ds_fused", "bayes_sonar", "ds_sonar"):
        assert 0.0 <= info["metrics"][name]["coverage"] <= 1.0
    env.close()


def test_map_metrics_score_what_the_sensors_observed():
    env = make(use_sift=False)
    env.reset(seed=2)
    for _ in range(5):
        env.step(np.array([0.3, 0.4]))
    base = env.unwrapped
    got = base.map_metrics()
    assert set(got) == {"bayes_sonar", "bayes_fused", "ds_sonar", "ds_fused"}
    truth, mapper = base.ground_truth, base.mapper
    seen = mapper.observed("sonar")
    p = mapper.bayes_sonar.prob()[seen]
    assert got["bayes_sonar"]["brier"] == pytest.approx(np.mean((p - truth[seen]) ** 2))
    assert got["bayes_sonar"]["n_observed"] == seen.sum()
    assert "mean_ignorance" not in got["bayes_sonar"]
    m_oe = mapper.ds_sonar.masses[..., 2][seen]
    assert got["ds_sonar"]["mean_ignorance"] == pytest.approx(m_oe.mean())
    env.close()


def test_metrics_every_n_steps():
    env = make(use_sift=False, metrics_every=3)
    env.reset(seed=1)
    has = []
    for _ in range(6):
        *_, info = env.step(np.array([0.0, 0.5]))  # turning in place: no collision
        has.append("metrics" in info)
    assert has == [False, False, True, False, False, True]
    env.close()


# ------------------------------------------------------------ starting state


def test_drawn_start_and_goal_are_free_and_reachable():
    env = make(use_sift=False)
    base = env.unwrapped
    for seed in range(3):
        _, info = env.reset(seed=seed)
        truth, spec = base.ground_truth, base.map_spec
        clearance = ndimage.distance_transform_edt(~truth) * spec.resolution
        for name, xy in (("start", info["start"][:2]), ("goal", info["goal"])):
            r, c = spec.world_to_cell(*xy)
            # Drawn with a margin: centre-to-centre clearance > robot_radius + 0.1 m.
            assert clearance[r, c] > base.robot_radius + sim.env.SAMPLE_MARGIN, name
        path = planner.astar(truth, spec, tuple(info["start"][:2]),
                             tuple(info["goal"]))
        assert path is not None
    env.close()


def test_options_fix_start_and_goal(office_task):
    start, goal = office_task
    env = make(use_sift=False)
    obs, _info = env.reset(seed=0, options={"start": start, "goal": goal})
    np.testing.assert_allclose(obs["pose"][:2], start[:2], atol=0.02)
    assert_array_equal(env.unwrapped.goal, goal)
    obs2, _ = env.reset(seed=99, options={"start": "default", "goal": "default"})
    np.testing.assert_allclose(obs2["pose"], obs["pose"], atol=1e-6)
    env.close()


# ------------------------------------------------------------------ render


@pytest.mark.gl
def test_render_rgb_array_shows_map_and_camera(small_world):
    env = gym.make("sonarsift/OfficeNav-v0", world_config=small_world, use_sift=True,
                   render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8
    assert frame.ndim == 3
    assert frame.shape[2] == 3
    base = env.unwrapped
    spec = base.map_spec
    map_w = round(spec.shape[1] * mapview.RENDER_PX_PER_M * spec.resolution)
    # camera view beside the map, scaled to its height
    assert frame.shape[1] > map_w
    assert frame[:, map_w + 4:].std() > 0
    # drawing a path changes the picture
    base.planned_path = np.array([base.pose()[:2], base.goal])
    assert not np.array_equal(env.render(), frame)
    env.close()


@pytest.mark.gl
@pytest.mark.parametrize(
    ("env_id", "kwargs", "seeds"),
    [
        ("sonarsift/OfficeNav-v0", {}, [0]),
        ("sonarsift/OfficeNav-v0", {"map_resolution": 0.07}, [0]),
        ("sonarsift/RandomOfficeNav-v0", {}, [0, 1, 2]),
    ],
)
def test_render_frames_have_even_sides(env_id, kwargs, seeds, small_world):
    env = gym.make(env_id, world_config=small_world, use_sift=False, render_mode="rgb_array",
                   **kwargs)
    for seed in seeds:
        env.reset(seed=seed)
        frame = env.render()
        assert frame.shape[0] % 2 == 0, frame.shape
        assert frame.shape[1] % 2 == 0, frame.shape
        env.step(np.array([0.2, 0.3], np.float32))
        assert env.render().shape == frame.shape  # fixed for a scene
    env.close()


# ------------------------------------------------------------- before reset


def test_step_before_reset_raises():
    env = make(use_sift=False, render_mode="rgb_array")
    with pytest.raises(RuntimeError, match=r"call reset\(\) first"):
        env.unwrapped.step(np.zeros(2))
    with pytest.raises(RuntimeError, match=r"call reset\(\) first"):
        env.unwrapped.render()
    env.close()


# --------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"fusion": "dempster"}, "fusion"),
        ({"stereo_every": -1}, "stereo_every"),
        ({"stereo_every": 0}, "stereo_every"),
        ({"map_size": 1}, "map_size"),
        ({"map_resolution": 0.0}, "map_resolution"),
        ({"control_dt": -0.1}, "control_dt"),
        ({"metrics_every": 0}, "metrics_every"),
        ({"dropout_prob": 1.5}, "dropout_prob"),
        ({"t_o": 0.5}, "t_o"),
        ({"render_mode": "human"}, "render_mode"),
        ({"world_config": {"camera_width": 10}}, "world_config"),
    ],
)
def test_bad_kwargs(kwargs, match):
    with pytest.raises(ValueError, match=match):
        sim.OfficeNavEnv(**kwargs)


def test_default_robot_radius_is_the_chassis_circumscribed_radius():
    env = gym.make("sonarsift/OfficeNav-v0")
    assert env.unwrapped.robot_radius == pytest.approx(sim.robot_geometry().circumscribed_radius)
    env.close()


def test_low_map_follows_the_low_band_switch():
    # Without stereo nothing is mapped under the ring: zeros of the map's
    # shape with the band (the default), None without it; the band is the
    # world's: from the ground-truth band's lower edge up to the ring.
    env = make(use_sift=False)
    env.reset(seed=3)
    base = env.unwrapped
    low = base.low_map()
    assert low.shape == base.map_spec.shape
    assert not low.any()
    cfg = base.world.config
    assert base.mapper.low_band == pytest.approx(
        (cfg.sonar_height - cfg.truth_band, cfg.sonar_height))
    env.close()
    env = make(use_sift=False, low_band=False)
    env.reset(seed=3)
    assert env.unwrapped.low_map() is None
    assert env.unwrapped.mapper.low_band is None
    env.close()


# ----------------------------------------------------------------- episode length


@pytest.fixture(scope="module")
def hall(tmp_path_factory):
    """An empty 20 m x 3 m floor: the shortest route between two points on a row is their gap."""
    path = tmp_path_factory.mktemp("hall") / "hall.xml"
    path.write_text("""<mujoco model="hall">
  <worldbody>
    <light name="lamp" pos="10 1.5 5" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="10 1.5 0.05" pos="10 1.5 0"/>
  </worldbody>
</mujoco>
""")
    return path


@pytest.mark.parametrize(("goal_x", "route"), [(19.05, 18.0), (3.05, 2.0)])
def test_episode_length_follows_the_route(hall, goal_x, route):
    env = make(scene=str(hall), use_sift=False)
    try:
        _, info = env.reset(seed=0, options={"start": (1.05, 1.45, 0.0), "goal": (goal_x, 1.45)})
        assert info["route_length"] == pytest.approx(route, abs=1e-9)
        u = env.unwrapped
        drive = route / (u.world.config.max_linear_speed * u.control_dt)
        want = max(sim.MIN_EPISODE_STEPS, math.ceil(sim.ROUTE_TIME_FACTOR * drive))
        assert info["max_steps"] == want == u.max_steps
        assert want == (720 if route > 10 else 500)
    finally:
        env.close()


def test_max_steps_truncates_and_is_checked(hall):
    env = make(scene=str(hall), use_sift=False, max_steps=3)
    try:
        env.reset(seed=0, options={"start": (1.05, 1.45, 0.0), "goal": (19.05, 1.45)})
        flags = [env.step(np.zeros(2, np.float32))[2:4] for _ in range(3)]
        assert flags == [(False, False), (False, False), (False, True)]
    finally:
        env.close()
    with pytest.raises(ValueError, match="max_steps"):
        make(scene=str(hall), max_steps=0)
