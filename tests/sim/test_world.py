"""World tests against independent truth: geometry worked out by hand, not read back from MuJoCo."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
from raster_truth import assert_sandwich, disc_sd, rect_sd

from sonarsift import sim
from sonarsift.sim import WorldConfig, make_world
from sonarsift.sim._assets import assets_dir

# ARIA's p3dx.p sonar table: x, y (mm, from the wheel-axle midpoint), heading (deg).
ARIA_SONARS = np.array(
    [
        (69, 136, 90),
        (114, 119, 50),
        (148, 78, 30),
        (166, 27, 10),
        (166, -27, -10),
        (148, -78, -30),
        (114, -119, -50),
        (69, -136, -90),
        (-157, -136, -90),
        (-203, -119, -130),
        (-237, -78, -150),
        (-255, -27, -170),
        (-255, 27, 170),
        (-237, 78, 150),
        (-203, 119, 130),
        (-157, 136, 90),
    ],
    float,
)


def scene_xml(body: str, *, floor=(0.0, 0.0, 6.0, 6.0), extra: str = "") -> str:
    cx, cy, hx, hy = floor
    return f"""<mujoco model="test">
  {extra}
  <worldbody>
    <light name="lamp" pos="0 0 5" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="{hx} {hy} 0.05" pos="{cx} {cy} 0"/>
    {body}
  </worldbody>
</mujoco>
"""


def write(tmp_path: Path, body: str, name: str = "scene.xml", **kw) -> Path:
    path = tmp_path / name
    path.write_text(scene_xml(body, **kw))
    return path


def transducers(start) -> np.ndarray:
    """World (x, y, θ) of the 16 sonars for a robot at ``start``, from the ARIA table."""
    x0, y0, t0 = start
    c, s = math.cos(t0), math.sin(t0)
    lx, ly = ARIA_SONARS[:, 0] / 1000, ARIA_SONARS[:, 1] / 1000
    return np.stack(
        [x0 + c * lx - s * ly, y0 + s * lx + c * ly, np.radians(ARIA_SONARS[:, 2]) + t0], 1
    )


def wall_range(sonar, wall_x, y_lo, y_hi, aperture, max_range):
    """Nearest distance in the cone to the segment x = wall_x, y in [y_lo, y_hi]; inf if none."""
    xs, ys, ts = sonar
    if wall_x <= xs:
        return math.inf
    seen_lo = math.atan2(y_lo - ys, wall_x - xs)
    seen_hi = math.atan2(y_hi - ys, wall_x - xs)
    ts = math.atan2(math.sin(ts), math.cos(ts))
    lo, hi = max(seen_lo, ts - aperture / 2), min(seen_hi, ts + aperture / 2)
    if lo > hi:
        return math.inf
    phi = min(max(0.0, lo), hi)  # the direction closest to the wall normal (+x)
    r = (wall_x - xs) / math.cos(phi)
    return r if r < max_range else math.inf


# ----------------------------------------------------------------------------- config


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("sonar_max_range", -1.0),
        ("sonar_min_range", -0.1),
        ("sonar_aperture_deg", 0.0),
        ("sonar_aperture_deg", 180.0),
        ("sonar_aperture_deg", -5.0),
        ("stereo_baseline", 0.0),
        ("sonar_rays", 0),
        ("camera_width", 0),
        ("camera_fovy_deg", 180.0),
        ("timestep", 0.0),
        ("timestep", 0.05),
        ("dropout_prob", 1.5),
        ("range_sigma_rel", -0.1),
        ("max_linear_speed", 0.0),
        ("sonar_aperture_deg", float("nan")),
        ("sonar_rays", 2.5),
    ],
)
def test_config_rejects_nonsense(field, value):
    with pytest.raises(ValueError, match=field):
        WorldConfig(**{field: value})


def test_config_rejects_min_range_at_or_above_max():
    with pytest.raises(ValueError, match="sonar_min_range"):
        WorldConfig(sonar_min_range=5.0, sonar_max_range=5.0)


def test_config_rejects_elevation_outside_cone():
    with pytest.raises(ValueError, match="sonar_elevations_deg"):
        WorldConfig(sonar_aperture_deg=20.0, sonar_elevations_deg=(0.0, 15.0))


def test_config_is_frozen():
    cfg = WorldConfig()
    with pytest.raises(AttributeError):
        cfg.sonar_max_range = 3.0  # type: ignore[misc]


# ----------------------------------------------------------------------------- robot file


def test_robot_file_follows_menagerie_conventions():
    spec = mujoco.MjSpec.from_file(str(assets_dir() / "pioneer.xml"))
    assert spec.find_default("visual") is not None
    assert spec.find_default("collision") is not None
    assert [k.name for k in spec.keys] == ["home"]
    model = spec.compile()
    for objtype, count in [
        (mujoco.mjtObj.mjOBJ_BODY, model.nbody),
        (mujoco.mjtObj.mjOBJ_JOINT, model.njnt),
        (mujoco.mjtObj.mjOBJ_GEOM, model.ngeom),
        (mujoco.mjtObj.mjOBJ_SITE, model.nsite),
        (mujoco.mjtObj.mjOBJ_CAMERA, model.ncam),
        (mujoco.mjtObj.mjOBJ_SENSOR, model.nsensor),
        (mujoco.mjtObj.mjOBJ_ACTUATOR, model.nu),
    ]:
        first = 1 if objtype == mujoco.mjtObj.mjOBJ_BODY else 0  # the world body has its own name
        for i in range(first, count):
            assert mujoco.mj_id2name(model, objtype, i), f"unnamed {objtype.name} {i}"
    # About 0.45 m across: the collision chassis and wheels.
    assert model.nu == 2
    assert model.ncam == 2


def test_viewer_scene_compiles_with_robot():
    model = mujoco.MjModel.from_xml_path(str(assets_dir() / "scene.xml"))
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "pioneer/base") > 0
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home") >= 0


# ----------------------------------------------------------------------------- driving


@pytest.fixture(scope="module")
def open_world(tmp_path_factory):
    path = write(tmp_path_factory.mktemp("open"), "", floor=(0, 0, 10, 10))
    with make_world(path, start=(0, 0, 0)) as world:
        yield world


# The velocity servos settle in well under 0.3 s (torque limit 3 N·m per wheel gives
# ~5 m/s² of acceleration on 11 kg); after that the ellipsoid tyres roll without slip,
# so increments measured from t = 0.5 s match the command to ~1 % (the wheel joints'
# damping costs 0.4 % of speed at 0.5 m/s). The heading must not matter: with pyramidal
# friction cones (edges along the world axes) a straight run at 0.75 m/s and heading 1.0
# curved by 0.04 rad; 0.01 rad over 2 s is a 1 cm sideways drift at the end.
@pytest.mark.parametrize(("v", "heading"), [(0.5, 0.4), (-0.3, 0.4), (0.75, 1.0), (0.75, 2.0)])
def test_forward_command_moves_v_times_t(open_world, v, heading):
    w = open_world
    w.reset((0.0, 0.0, heading))
    w.step(v, 0.0, 0.5)
    p0 = w.pose()
    w.step(v, 0.0, 2.0)
    p1 = w.pose()
    along = (p1[:2] - p0[:2]) @ [math.cos(heading), math.sin(heading)]
    across = (p1[:2] - p0[:2]) @ [-math.sin(heading), math.cos(heading)]
    assert along == pytest.approx(v * 2.0, rel=0.02)
    assert abs(across) < 0.01
    assert abs(p1[2] - heading) < 0.01
    assert w.time == pytest.approx(2.5)


@pytest.mark.parametrize("omega", [1.0, -0.6])
def test_turn_command_turns_omega_times_t(open_world, omega):
    w = open_world
    w.reset((1.0, 2.0, 0.0))
    w.step(0.0, omega, 0.5)
    p0 = w.pose()
    w.step(0.0, omega, 2.0)
    p1 = w.pose()
    turned = math.atan2(math.sin(p1[2] - p0[2]), math.cos(p1[2] - p0[2]))
    assert turned == pytest.approx(omega * 2.0 - 2 * math.pi * (abs(omega * 2) > math.pi), rel=0.02)
    # Turning in place about the axle midpoint: the pose origin stays put.
    assert np.hypot(*(p1[:2] - [1.0, 2.0])) < 0.02


def _tilt_deg(w) -> float:
    """Angle between the chassis' z axis and the vertical, degrees."""
    _, qx, qy, _ = w.data.qpos[w._qadr + 3: w._qadr + 7]
    return math.degrees(math.acos(min(1.0, max(-1.0, 1 - 2 * (qx * qx + qy * qy)))))


def test_braking_at_full_torque_cannot_tip_the_base(open_world):
    """The motors' hardest stop stays below the tip-over deceleration g·d/h.

    Braking pitches the chassis about the wheels' contact line; gravity on
    the centre of mass, d behind the axle and h above the floor, holds it
    down up to a deceleration g·d/h. Values read off the compiled model.
    """
    w = open_world
    w.reset((0.0, 0.0, 0.0))
    m = w.model
    base = w._base
    com = w.data.subtree_com[base] - w.data.xpos[base]  # world frame = base frame at θ = 0
    d, h = -float(com[0]), float(com[2])
    mass = float(m.body_subtreemass[base])
    torque = float(m.actuator_forcerange[w._act[0], 1])
    a_brake = 2 * torque / (w._wheel_radius * mass)
    assert d > 0
    assert h > 0
    assert a_brake < 9.81 * d / h


@pytest.mark.parametrize(("v0", "v1"), [(0.75, -0.75), (0.75, 0.0), (-0.75, 0.75), (0.5, -0.2)])
def test_hard_stops_keep_the_chassis_level(open_world, v0, v1):
    """A reversal at full speed leaves the ring level: a pitched ring's cones hit the floor."""
    w = open_world
    w.reset((2.0, 5.0, 0.0))
    w.step(v0, 0.0, 1.0)
    worst = 0.0
    for _ in range(10):
        w.step(v1, 0.0, 0.1)
        worst = max(worst, _tilt_deg(w))
    assert worst < 1.0


def test_speed_is_clipped_to_limits(open_world):
    w = open_world
    w.reset((0.0, 0.0, 0.0))
    w.step(10.0, 0.0, 1.0)
    x0 = w.pose()[0]
    w.step(10.0, 0.0, 1.0)
    assert w.pose()[0] - x0 == pytest.approx(w.config.max_linear_speed, rel=0.02)


def test_reset_restores_rest_and_time(open_world):
    w = open_world
    w.step(0.5, 0.3, 0.5)
    w.reset((2.0, -1.0, 1.0))
    np.testing.assert_allclose(w.pose(), [2.0, -1.0, 1.0], atol=1e-9)
    assert w.time == 0.0
    assert np.all(w.data.qvel == 0)


def test_step_rejects_bad_commands(open_world):
    with pytest.raises(ValueError, match="non-finite"):
        open_world.step(float("nan"), 0.0)
    with pytest.raises(ValueError, match="duration"):
        open_world.step(0.1, 0.0, duration=0.0)


def test_collision_with_wall_is_reported(tmp_path):
    path = write(tmp_path, '<geom name="wall" type="box" pos="1.0 0 0.5" size="0.05 2 0.5"/>')
    with make_world(path, start=(0, 0, 0)) as w:
        assert not w.collided()
        seen = []
        for _ in range(30):
            w.step(0.5, 0.0, 0.1)
            seen.append(w.collided())
        # Pushed into the wall, the chassis rocks on and off it within a command:
        # every step from the first touch on touched it.
        first = seen.index(True)
        assert first < 25
        assert all(seen[first:])
        assert w.last_contact == "wall"
        # Chassis front (0.185 m ahead of the axle) stops at the wall face x = 0.95.
        assert w.pose()[0] < 0.95 - 0.185 + 0.02


# ----------------------------------------------------------------------------- sonar


@pytest.mark.parametrize("heading", [0.0, 0.35, -0.8])
@pytest.mark.parametrize("wall_x", [0.9, 2.3])
def test_sonar_matches_analytic_wall_distance(tmp_path, heading, wall_x):
    # Wall face at x = wall_x, spanning y in [-3, 3].
    body = f'<geom name="wall" type="box" pos="{wall_x + 0.05} 0 1" size="0.05 3 1"/>'
    cfg = WorldConfig()
    with make_world(write(tmp_path, body), start=(0, 0, heading), config=cfg) as w:
        scan = w.sonar()
    truth_poses = transducers((0.0, 0.0, heading))
    np.testing.assert_allclose(scan.poses[:, :2], truth_poses[:, :2], atol=1e-3)
    dtheta = np.angle(np.exp(1j * (scan.poses[:, 2] - truth_poses[:, 2])))
    np.testing.assert_allclose(dtheta, 0, atol=1e-6)
    spacing = cfg.sonar_aperture / (cfg.sonar_rays - 1)
    seen = 0
    for i, pose in enumerate(truth_poses):
        r = wall_range(pose, wall_x, -3.0, 3.0, cfg.sonar_aperture, cfg.sonar_max_range)
        if math.isinf(r):
            assert scan.no_echo[i], f"sonar {i} saw something, expected no echo"
            assert scan.ranges[i] == cfg.sonar_max_range
        else:
            seen += 1
            assert not scan.no_echo[i], f"sonar {i} missed the wall at {r:.3f} m"
            # A fan of rays can only overestimate the cone's nearest distance, by at most
            # the half ray spacing's cosine error (plus the 1 mm of the table's rounding);
            # "within a cell" (5 cm) holds a fortiori.
            assert r - 1e-3 <= scan.ranges[i] <= r / math.cos(spacing / 2) + 1e-3
            assert abs(scan.ranges[i] - r) < 0.05
    assert seen >= 3


def _sonar_by_single_rays(world) -> np.ndarray:
    """First echo of every fan from one ``mj_ray`` per ray with no cutoff: the reference."""
    m, d, cfg = world.model, world.data, world.config
    mujoco.mj_kinematics(m, d)
    out = np.full(16, cfg.sonar_max_range)
    gid = np.zeros(1, np.int32)
    # The rays ignore the chassis body and the geom groups only the robot's parts use.
    base = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "pioneer/base")
    robot = m.body_rootid[m.geom_bodyid] == base
    only_robot = set(m.geom_group[robot].tolist()) - set(m.geom_group[~robot].tolist())
    groups = np.array([0 if g in only_robot else 1 for g in range(6)], np.uint8)
    for i, name in enumerate(sim.world.SONAR_NAMES):
        site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "pioneer/" + name)
        p, rot = d.site_xpos[site], d.site_xmat[site].reshape(3, 3)
        for local in world.ray_directions:
            r = mujoco.mj_ray(m, d, p, rot @ local, groups, 1, base, gid)
            if gid[0] >= 0 and m.geom(gid[0]).name != "floor" and r < out[i]:
                out[i] = r
    return out


def test_sonar_cutoff_shortcut_changes_no_reading():
    # sonar() first casts each fan only a little past its previous echo; over a drive with
    # turns, jumps (reset) and walls near and far, every reading must equal the plain cast.
    with make_world("office", seed=0) as w:
        rng = np.random.default_rng(4)
        route = w.survey_route()
        picks = zip((0, len(route) // 3, -1), (1.57, 0.0, -2.0), strict=True)
        starts = [(*route[j], h) for j, h in picks]
        for k in range(90):
            if k % 30 == 0:
                w.reset(starts[k // 30])
            w.step(*(rng.uniform(-1, 1, 2) * (0.75, 1.5)), 0.1)
            scan = w.sonar()
            np.testing.assert_allclose(scan.ranges, _sonar_by_single_rays(w), rtol=0, atol=1e-9)
            np.testing.assert_array_equal(scan.no_echo, scan.ranges == w.config.sonar_max_range)


def test_wall_beyond_max_range_gives_no_echo(tmp_path):
    path = write(
        tmp_path,
        '<geom name="wall" type="box" pos="5.55 0 1" size="0.05 3 1"/>',
        floor=(0, 0, 8, 8),
    )
    with make_world(path, start=(0, 0, 0)) as w:
        scan = w.sonar()
        assert scan.no_echo.all()
        np.testing.assert_array_equal(scan.ranges, 5.0)
    with make_world(path, start=(0, 0, 0), config=WorldConfig(sonar_max_range=8.0)) as w:
        scan = w.sonar()
        # Control: with a longer range the two front sonars (±10°) see the wall at ~5.33 m.
        assert not scan.no_echo[3]
        assert not scan.no_echo[4]
        assert scan.ranges[3] == pytest.approx(5.5 - 0.166, abs=0.01)


def test_pillar_outside_every_aperture_is_not_seen(tmp_path):
    # A thin pillar at bearing 70° from the robot, 1.5 m away: in the gap between the
    # 50° cone (37.5-62.5°) and the 90° cone (77.5-102.5°).
    px, py = 1.5 * math.cos(math.radians(70)), 1.5 * math.sin(math.radians(70))
    body = f'<geom name="pillar" type="cylinder" pos="{px} {py} 0.5" size="0.04 0.5"/>'
    path = write(tmp_path, body)
    with make_world(path, start=(0, 0, 0)) as w:
        assert w.sonar().no_echo.all()
    # Control: a 40° cone on the 90° sonar (70-110°) reaches the pillar's near edge.
    cfg = WorldConfig(sonar_aperture_deg=40.0, sonar_rays=41)
    with make_world(path, start=(0, 0, 0), config=cfg) as w:
        scan = w.sonar()
    s0 = transducers((0, 0, 0))[0]
    expected = math.hypot(px - s0[0], py - s0[1]) - 0.04
    assert not scan.no_echo[0]
    assert scan.ranges[0] == pytest.approx(expected, abs=0.01)


def test_elevated_rays_skip_the_floor(tmp_path):
    # Rays 10° down hit the floor 1.1 m out; floor hits are not echoes.
    cfg = WorldConfig(sonar_elevations_deg=(-10.0, 0.0, 10.0))
    with make_world(write(tmp_path, ""), start=(0, 0, 0), config=cfg) as w:
        assert w.sonar().no_echo.all()


def test_sonar_noise_is_off_by_default_and_seeded(tmp_path):
    path = write(tmp_path, '<geom name="wall" type="box" pos="2.05 0 1" size="0.05 3 1"/>')
    with make_world(path, start=(0, 0, 0), seed=3) as w:
        np.testing.assert_array_equal(w.sonar().ranges, w.sonar().ranges)
    cfg = WorldConfig(range_sigma_rel=0.02, dropout_prob=0.1)
    scans = []
    for _ in range(2):
        with make_world(path, start=(0, 0, 0), seed=7, config=cfg) as w:
            scans.append(np.array([w.sonar().ranges for _ in range(5)]))
    np.testing.assert_array_equal(scans[0], scans[1])
    with make_world(path, start=(0, 0, 0), seed=8, config=cfg) as w:
        other = np.array([w.sonar().ranges for _ in range(5)])
    assert not np.array_equal(other, scans[0])


def test_range_noise_is_proportional_to_range(tmp_path):
    path = write(tmp_path, '<geom name="wall" type="box" pos="2.05 0 1" size="0.05 3 1"/>')
    cfg = WorldConfig(range_sigma_rel=0.03)
    with make_world(path, start=(0, 0, 0), seed=1, config=cfg) as w:
        r = np.array([w.sonar().ranges[3] for _ in range(400)])
    true = 2.0 - 0.166
    # Mean and σ of 400 draws: standard errors 0.15 % and 3.5 % of σ·r.
    assert r.mean() == pytest.approx(true, abs=4 * 0.03 * true / 20)
    assert r.std() == pytest.approx(0.03 * true, rel=0.15)


def test_dropouts_and_specular_misses(tmp_path):
    path = write(tmp_path, '<geom name="wall" type="box" pos="1.05 0 1" size="0.05 3 1"/>')
    with make_world(path, start=(0, 0, 0), seed=1, config=WorldConfig(dropout_prob=1.0)) as w:
        scan = w.sonar()
        assert scan.no_echo.all()
        assert np.all(scan.ranges == 5.0)
    cfg = WorldConfig(specular_prob=1.0, specular_incidence_deg=20.0)
    with make_world(path, start=(0, 0, 0), seed=1, config=cfg) as w:
        scan = w.sonar()
    # Sonars 3, 4 (±10°) see the wall's normal inside their cone: incidence ~0, kept.
    # Sonars 2, 5 (±30°) see it at 17.5° at best: kept (< 20°); sonars 1, 6 (±50°): 37.5°, lost.
    assert not scan.no_echo[[2, 3, 4, 5]].any()
    assert scan.no_echo[[1, 6]].all()


# ----------------------------------------------------------------------------- ground truth


GT_BODY = """
<geom name="wall_s" type="box" pos="3 0.1 1" size="3 0.1 1"/>
<geom name="wall_w" type="box" pos="0.1 3 1" size="0.1 3 1"/>
<geom name="desk" type="box" pos="3.3 2.2 0.4" size="0.6 0.3 0.4" euler="0 0 30"/>
<geom name="pillar" type="cylinder" pos="4.5 4.5 1" size="0.23 1"/>
<geom name="ball" type="sphere" pos="1.5 4.6 0.35" size="0.2"/>
<geom name="tilted" type="box" pos="2.0 1.0 0.2" size="0.3 0.3 0.06" euler="90 0 0"/>
<geom name="tabletop" type="box" pos="4.6 1.2 0.73" size="0.5 0.4 0.02"/>
<geom name="mat" type="box" pos="1.2 1.2 0.02" size="0.4 0.4 0.02"/>
"""


def test_ground_truth_matches_known_geometry(tmp_path):
    path = write(tmp_path, GT_BODY, floor=(3, 3, 3, 3), extra='<compiler angle="degree"/>')
    with make_world(path, start=(2.5, 3.5, 0)) as w:
        occ, spec = w.ground_truth(0.05)
    assert spec.origin == (0.0, 0.0)
    assert spec.shape == (120, 120)

    # Band z in [0.1, 0.3]: the sphere (centre 0.35, r 0.2) is cut at z = 0.3: radius
    # sqrt(0.2² − 0.05²); the 90°-tilted box stands 0.3 tall and 0.06 thick in y.
    def sd(X, Y):
        return np.minimum.reduce([
            rect_sd(X, Y, 3.0, 0.1, 3.0, 0.1),
            rect_sd(X, Y, 0.1, 3.0, 0.1, 3.0),
            rect_sd(X, Y, 3.3, 2.2, 0.6, 0.3, math.radians(30)),
            disc_sd(X, Y, 4.5, 4.5, 0.23),
            disc_sd(X, Y, 1.5, 4.6, math.sqrt(0.2**2 - 0.05**2)),
            rect_sd(X, Y, 2.0, 1.0, 0.3, 0.06),
        ])

    assert_sandwich(occ, spec, sd, n=12)
    # Walls aligned with cell edges occupy exactly their cells, no neighbour.
    assert occ[:4, :120].all()
    assert not occ[4, 10:20].any()
    assert occ[10:20, :4].all()
    assert not occ[30:40, 4].any()
    # The table top (z 0.71-0.75) and the mat (z 0-0.04) miss the band.
    assert not occ[spec.world_to_cell(4.6, 1.2)]
    assert not occ[spec.world_to_cell(1.2, 1.2)]


def test_ground_truth_keeps_panels_thinner_than_a_cell(tmp_path):
    """A 3 cm desk panel between cell centres still occupies the cells it passes through."""
    body = '<geom name="panel" type="box" pos="2.0 3.0 0.3" size="0.015 0.5 0.3"/>'
    path = write(tmp_path, body, floor=(3, 3, 3, 3))
    with make_world(path, start=(1.0, 1.0, 0)) as w:
        occ, spec = w.ground_truth(0.1)
    # x in [1.985, 2.015] lies in column 19 ([1.9, 2.0)) and 20 ([2.0, 2.1)).
    rows = slice(26, 34)  # y in [2.6, 3.4), inside the panel's [2.5, 3.5]
    assert occ[rows, 19].all()
    assert occ[rows, 20].all()
    assert not occ[:, :19].any()
    assert not occ[:, 21:].any()
    assert_sandwich(occ, spec, lambda X, Y: rect_sd(X, Y, 2.0, 3.0, 0.015, 0.5), n=12)


def test_ground_truth_of_tilted_capsule_and_ellipsoid(tmp_path):
    body = """
    <geom name="cap" type="capsule" fromto="1 1 0.2 3 1 0.2" size="0.1"/>
    <geom name="egg" type="ellipsoid" pos="4 4 0.2" size="0.5 0.2 0.3" euler="0 0 45"/>
    """
    path = write(tmp_path, body, floor=(3, 3, 3, 3), extra='<compiler angle="degree"/>')
    with make_world(path, start=(1.0, 4.0, 0)) as w:
        occ, spec = w.ground_truth(0.05)
    X, Y = spec.cell_centres()
    # Ellipsoid centre in the band: footprint is its equatorial ellipse (cell-centre rule).
    a = math.radians(45)
    u = (X - 4) * math.cos(a) + (Y - 4) * math.sin(a)
    v = -(X - 4) * math.sin(a) + (Y - 4) * math.cos(a)
    egg = (u / 0.5) ** 2 + (v / 0.2) ** 2 <= 1
    far = np.hypot(X - 4, Y - 4) > 0.8
    np.testing.assert_array_equal(occ[~far & (X > 3)], egg[~far & (X > 3)])

    # Capsule axis at z = 0.2 inside the band: footprint is the 2-D stadium
    # (sampled along the axis: 65 spheres, so allow their scalloping, < 1 mm here).
    def cap_sd(X, Y):
        t = np.clip(X, 1.0, 3.0)
        return np.hypot(X - t, Y - 1.0) - 0.1

    near_cap = np.hypot(X - np.clip(X, 1, 3), Y - 1) < 0.5
    assert_sandwich(np.where(near_cap, occ, False), spec, cap_sd, n=12)


def test_ground_truth_indexing_and_resolution(tmp_path):
    path = write(tmp_path, GT_BODY, floor=(3, 3, 3, 3), extra='<compiler angle="degree"/>')
    with make_world(path, start=(2.5, 3.5, 0)) as w:
        occ, spec = w.ground_truth(0.1)
        assert spec.shape == (60, 60)
        assert occ[spec.world_to_cell(4.5, 4.5)]
        assert not occ[spec.world_to_cell(2.5, 3.5)]
        with pytest.raises(ValueError, match="resolution"):
            w.ground_truth(0.0)


# ----------------------------------------------------------------------------- scenes & input


def test_custom_numerics_are_read(tmp_path):
    extra = """<custom>
    <numeric name="start" data="1.0 1.5 0.5"/>
    <numeric name="goal" data="4 4"/>
    <numeric name="survey_route" data="1 1 2 2 3 3"/>
  </custom>"""
    with make_world(write(tmp_path, "", extra=extra)) as w:
        np.testing.assert_allclose(w.default_start, [1.0, 1.5, 0.5])
        np.testing.assert_allclose(w.default_goal, [4, 4])
        np.testing.assert_allclose(w.survey_route(), [[1, 1], [2, 2], [3, 3]])
        np.testing.assert_allclose(w.pose(), [1.0, 1.5, 0.5], atol=1e-9)


def test_scene_without_floor_light_or_numerics(tmp_path):
    path = tmp_path / "bare.xml"
    path.write_text(
        '<mujoco><worldbody><geom name="box" type="box" pos="3 3 0.5" '
        'size="0.5 0.5 0.5"/></worldbody></mujoco>'
    )
    with make_world(path) as w:
        assert w.model.nlight >= 1
        floor = mujoco.mj_name2id(w.model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        assert floor >= 0
        assert w.survey_route() is None
        assert w.default_start is None
        assert w.default_goal is None
        _occ, spec = w.ground_truth(0.05)
        # The added floor reaches 1 m past the box; the default start keeps 0.4 m clearance.
        assert spec.extent == pytest.approx((1.5, 4.5, 1.5, 4.5))
        x, y, _ = w.pose()
        gap = math.hypot(max(abs(x - 3) - 0.5, 0.0), max(abs(y - 3) - 0.5, 0.0))
        assert gap >= 0.4 - 1e-9
        assert min(x - 1.5, 4.5 - x, y - 1.5, 4.5 - y) >= 0.4 - 1e-9
        for _ in range(20):
            w.step(0.3, 0.2)
        assert not any(x.number for x in w.data.warning)


def test_missing_scene_file():
    with pytest.raises(FileNotFoundError, match=r"nowhere\.xml"):
        make_world("/tmp/definitely/nowhere.xml")


def test_malformed_xml(tmp_path):
    path = tmp_path / "broken.xml"
    path.write_text("<mujoco><worldbody><geom name='a' type='box'")
    with pytest.raises(ValueError, match="could not be parsed"):
        make_world(path)


def test_unknown_attribute_is_a_value_error(tmp_path):
    path = write(tmp_path, '<geom name="w" type="box" size="1 1 1" colour="red"/>')
    with pytest.raises(ValueError, match="colour"):
        make_world(path)


def test_scene_with_our_robot_is_refused():
    with pytest.raises(ValueError, match="already contains a Pioneer"):
        make_world(assets_dir() / "scene.xml")


def test_scene_with_joints_is_refused(tmp_path):
    body = '<body name="door" pos="2 2 0"><joint name="hinge"/><geom name="d" size="0.1"/></body>'
    with pytest.raises(ValueError, match="static geometry only"):
        make_world(write(tmp_path, body))


def test_start_inside_obstacle_or_off_floor(tmp_path):
    path = write(tmp_path, '<geom name="cabinet" type="box" pos="2 2 0.5" size="0.5 0.5 0.5"/>')
    with pytest.raises(ValueError, match="cabinet"):
        make_world(path, start=(2.0, 2.0, 0.0))
    with pytest.raises(ValueError, match="cabinet"):  # only the chassis overlaps
        make_world(path, start=(1.4, 2.0, 0.0))
    with pytest.raises(ValueError, match="outside the floor"):
        make_world(path, start=(7.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="start"):
        make_world(path, start=(1.0, float("nan")))
    with make_world(path, start=(0.5, 0.5, 0.0)) as w:
        with pytest.raises(ValueError, match="inside"):
            w.reset((2.0, 2.0, 0.0))


def test_bad_scene_and_config_arguments(tmp_path):
    with pytest.raises(ValueError, match="config"):
        make_world(write(tmp_path, ""), config={"sonar_max_range": 3})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="scene"):
        make_world(42)  # type: ignore[arg-type]


def test_no_renderer_before_first_stereo(tmp_path):
    # A GL context opened in a constructor would deadlock forked workers.
    with make_world(write(tmp_path, ""), start=(0, 0, 0)) as w:
        assert not w.has_renderer
        w.sonar()
        w.step(0.1, 0.0)
        assert not w.has_renderer


def test_public_names():
    assert set(sim.__all__) >= {"World", "WorldConfig", "make_world", "GLUnavailableError"}


def test_seed_restarts_the_noise_stream_only():
    cfg = sim.WorldConfig(range_sigma_rel=0.05, dropout_prob=0.1)
    with sim.make_world("office", seed=1, config=cfg) as world:
        world.seed(7)
        a = world.sonar().ranges
        b = world.sonar().ranges
        world.seed(7)
        np.testing.assert_array_equal(world.sonar().ranges, a)
        assert not np.array_equal(a, b)
        with pytest.raises(ValueError, match="seed"):
            world.seed("x")
