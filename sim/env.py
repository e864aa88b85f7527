"""Gymnasium environment: navigate an office while mapping it with sonar and SIFT stereo.

The env composes the parts instead of inheriting from them (dm_control's
Physics/Task split, Gymnasium-Robotics' ``PointMaze`` style):

- a :class:`sim.World` (the MuJoCo scene, robot, sonar ring and stereo pair),
  built in :meth:`OfficeNavEnv.reset`, never in ``__init__``, and reused while
  the scene does not change (``World.reset``);
- a :class:`fusion.Mapper` on the ground truth's :class:`fusion.GridSpec`,
  fed every step with the *same* sonar scan and the *same* landmarks for both
  the Bayes and the Dempster-Shafer grids, so the two methods are compared on
  identical data whichever one the agent sees;
- :mod:`planner` for the autopilot (:class:`sim.PotentialFieldPolicy`) and,
  through :mod:`planner.freespace`, for where a start and a goal may be drawn;
- :mod:`sim.mapview` for the observation's map crop and ``render()``'s picture;
- :func:`fusion.score_mapper` for the map scores in ``info["metrics"]``.

No OpenGL context is opened before the first camera frame: the World's
renderer is created lazily by ``World.stereo()``, which this module only calls
from ``reset``/``step``/``render``. A vector env that forks its workers
therefore never inherits a GL context from a dummy env. A process forked
*after* its parent opened a GL context cannot render at all (the driver's
state is copied without its threads, and the first GL call blocks forever):
such an env raises :class:`sim.GLUnavailableError` in ``reset`` instead of
hanging (:func:`sonarsift.sim._gl.check_not_forked`). ``gymnasium.make_vec``
starts its workers safely (:mod:`sonarsift.sim.vector`).

``close()`` drops the World (MuJoCo model, data and renderer); the next
``reset()`` builds it again, so an env can be closed and reused, as
Stable-Baselines3's ``check_env`` does.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from .. import fusion
from .._gymnasium import MIN_EPISODE_STEPS, ROUTE_TIME_FACTOR
from ..fusion import GridSpec, Landmarks, SonarModel, SonarScan
from ..fusion.sonar import INVERSE_MODELS
from ..planner import freespace
from ..planner.grid import navigation_function
from . import _gl, mapview
from .robot import robot_geometry
from .scene import SCENE_FAMILIES
from .world import World, WorldConfig, make_world

__all__ = ["OfficeNavEnv"]

#: Number of transducers in the Pioneer-style sonar ring.
N_SONARS = 16
#: Bound on |x|, |y| and on goal offsets, metres. Finite bounds keep
#: ``check_env`` quiet; no office scene is a kilometre across.
POSE_BOUND = 1000.0
#: Extra clearance (m) on top of the robot radius when *drawing* start and
#: goal poses, so a drawn pose is never grazing a wall.
SAMPLE_MARGIN = 0.10

_FUSION = ("bayes", "ds")
_OPTION_KEYS = frozenset({"start", "goal"})


def _wrap(theta: float) -> float:
    """Wrap an angle to [-π, π)."""
    return float((theta + math.pi) % (2.0 * math.pi) - math.pi)


def _check_number(name: str, value: Any, *, low: float | None = None, strict: bool = False,
                  high: float | None = None) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a number, got {value!r}") from exc
    if not math.isfinite(out):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if low is not None and (out <= low if strict else out < low):
        raise ValueError(f"{name} must be {'>' if strict else '>='} {low}, got {value!r}")
    if high is not None and out > high:
        raise ValueError(f"{name} must be <= {high}, got {value!r}")
    return out


def _check_int(name: str, value: Any, *, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if value < low:
        raise ValueError(f"{name} must be >= {low}, got {value!r}")
    return int(value)


def _real_vector(name: str, value: Any, n: int, what: str) -> np.ndarray:
    """Return ``value`` as a float64 vector of ``n`` finite real numbers.

    Raises
    ------
    ValueError
        Naming ``name``, for anything else: strings, mappings, booleans,
        complex or object values, another shape, NaN or infinity.
    """
    bad = f"{name} must be {what}, {n} finite real numbers"
    if value is None or isinstance(value, str | bytes | Mapping):
        raise ValueError(f"{bad}; got {value!r}")
    # A bool among numbers would silently become 0 or 1 in the array.
    if isinstance(value, Sequence) and any(isinstance(v, bool | np.bool_) for v in value):
        raise ValueError(f"{bad}; got booleans in {value!r}")
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:  # ragged nesting, unconvertible objects
        raise ValueError(f"{bad}; got {value!r}") from exc
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"{bad}; got {value!r} (dtype {arr.dtype})")
    if arr.shape != (n,):
        raise ValueError(f"{bad}; got shape {arr.shape}")
    out = arr.astype(np.float64)
    if not np.all(np.isfinite(out)):
        raise ValueError(f"{bad}; got {out.tolist()}")
    return out


def _check_seed(seed: Any) -> int | None:
    """``seed`` as a Python int >= 0 (numpy integers accepted), or None."""
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be None or an integer >= 0, got {seed!r}")
    return int(seed)


def _read_options(options: Any) -> dict[str, Any]:
    """Check ``reset``'s options before anything changes.

    Returns
    -------
    dict
        ``{"start": s, "goal": g}``: None (draw it), ``"default"`` (the
        scene's own) or a float64 vector (3 for the start, 2 for the goal).
        Whether a given point lies on the map and in free space depends on the
        scene and is checked later (:meth:`OfficeNavEnv._check_point`).
    """
    if options is None:
        return {"start": None, "goal": None}
    if not isinstance(options, Mapping):
        raise ValueError(f"options must be a dict or None, got {type(options).__name__}")
    unknown = sorted(repr(k) for k in options if k not in _OPTION_KEYS)
    if unknown:
        raise ValueError(
            f"unknown reset option(s) {', '.join(unknown)}; known: 'start', 'goal'")
    out: dict[str, Any] = {}
    for key, n, what in (("start", 3, "(x, y, theta)"), ("goal", 2, "(x, y)")):
        value = options.get(key)
        if value is None or (isinstance(value, str) and value == "default"):
            out[key] = value
        elif isinstance(value, str):
            raise ValueError(f"options[{key!r}] {value!r}: the only name known is 'default'")
        else:
            out[key] = _real_vector(f"options[{key!r}]", value, n, what)
    return out


def _free_beyond(truth: np.ndarray, spec: GridSpec, distance: float) -> np.ndarray:
    """Cells whose centre lies more than ``distance`` from every occupied cell's centre.

    The env's clearance rule (``sim.layout.check_layout`` checks generated
    layouts connected under it, for the default ``robot_radius``), stated in
    :mod:`planner.freespace`'s convention: clearance to an occupied cell's
    edge, half a cell nearer than its centre.
    """
    need = max(0.0, distance - 0.5 * spec.resolution)
    return freespace.free_for_robot(truth, spec, need, strict=True)


@dataclasses.dataclass(frozen=True)
class _Grid:
    """The ground truth of one scene and the free space start and goal draws use."""

    truth: np.ndarray  # bool occupancy
    spec: GridSpec
    free: np.ndarray  # where the robot may stand: centre > robot_radius from occupied centres
    pool: np.ndarray  # where poses are drawn: the same, + SAMPLE_MARGIN


class OfficeNavEnv(gym.Env):
    r"""Drive a Pioneer-like robot to a goal in an office while mapping it with sonar and stereo.

    ## Description

    The robot (differential drive, a ring of 16 sonars, a stereo camera pair;
    see ``docs/world.md``) starts somewhere in an office and must reach a goal
    point without touching anything. Every step it builds occupancy maps of
    what it has sensed: one sonar scan and, every ``stereo_every`` steps, one
    set of SIFT stereo landmarks go into **both** a Bayes grid and a
    Dempster-Shafer grid (``fusion.Mapper``), so the two fusion methods of the
    paper are always compared on identical measurements. ``fusion`` chooses
    which of the two fused maps the agent observes (and the autopilot plans
    on); map quality of both against the ground truth is reported in ``info``.
    ``sim.PotentialFieldPolicy`` is an autopilot (potential-field planning on
    the current map + a path follower): running it is the paper's pipeline
    end to end. An env that renders (SIFT, camera images, ``render()``)
    in a process forked after its parent opened a GL context raises
    :class:`sim.GLUnavailableError` from ``reset`` instead of hanging;
    ``gymnasium.make_vec`` starts its workers safely (``docs/env.md``).

    ## Action Space

    ``Box(-1, 1, (2,), float32)``, scaled to the robot's speed limits from
    ``WorldConfig``; values outside [-1, 1] are clipped. Anything but two
    finite real numbers (another shape, complex, boolean or non-numeric
    values, NaN, infinity) is a ``ValueError``.

    | Num | Action                         | Min | Max | Unit after scaling              |
    |-----|--------------------------------|-----|-----|---------------------------------|
    | 0   | linear velocity command v      | -1  | 1   | m/s, × ``max_linear_speed``     |
    | 1   | angular velocity command ω     | -1  | 1   | rad/s, × ``max_angular_speed``  |

    Each action is held for ``control_dt`` seconds of simulated time.

    ## Observation Space

    A ``Dict``:

    | Key     | Shape                | Dtype   | Meaning                                        |
    |---------|----------------------|---------|------------------------------------------------|
    | "sonar" | (16,)                | float32 | ranges in [0, R_max] m; no echo reads R_max    |
    | "pose"  | (3,)                 | float32 | true pose (x, y, θ), world frame, θ in [-π, π] |
    | "goal"  | (2,)                 | float32 | goal in the robot frame (x fwd, y left), m     |
    | "map"   | (map_size, map_size) | float32 | egocentric crop of the selected fused map      |
    | "left"  | (H, W, 3)            | uint8   | left image (only with ``camera_obs=True``)     |
    | "right" | (H, W, 3)            | uint8   | right image (only with ``camera_obs=True``)    |

    The map crop is P(occupied) of the Bayes fused map (``fusion="bayes"``)
    or the pignistic probability BetP(o) of the DS fused map (``fusion="ds"``),
    ½ where nothing is known and off the map. It is **rotated with the
    robot**: ``map[i, j]`` is the map at the robot-frame point
    ``((j - c)·res, (i - c)·res)``, ``c = (map_size - 1)/2``, ``res =
    map_resolution`` (columns run forward, rows to the left; row 0 is the
    robot's right, so draw it with ``origin="lower"`` to see the robot facing
    right). Bilinear interpolation.

    ## Rewards

    ``reward = progress + goal_bonus + collision + time``, each part returned
    in ``info["reward_parts"]``:

    - ``progress``: ``progress_weight × (d_prev − d)``, the decrease of the
      Euclidean distance to the goal during the step (m);
    - ``goal_bonus``: ``goal_reward`` on the step the goal is reached;
    - ``collision``: ``−collision_penalty`` on the step the robot touches an
      obstacle;
    - ``time``: ``−time_penalty`` every step.

    ## Starting State

    ``reset(seed=s)`` seeds ``self.np_random``; from it come the start pose
    and goal (drawn uniformly from the ground truth's free cells eroded by
    ``robot_radius`` + 0.1 m, the goal in the same connected component as the
    start and at least ``min_goal_distance`` away where possible, so it is
    reachable), the sensor-noise seed and, for ``scene="random"``, a new
    layout seed. ``options={"start": (x, y, θ), "goal": (x, y)}`` fixes either
    or both; ``"default"`` for either takes the scene's own
    (``World.default_start`` / ``World.default_goal``); None or a missing key
    draws it. A ``ValueError`` naming the option refuses anything else: an
    unknown key, ``options`` that is not a dict, a value that is not that
    many finite real numbers (strings other than ``"default"``, dicts,
    booleans, complex numbers, NaN), ``"default"`` for a scene without one, a
    point off the map or within ``robot_radius`` of an obstacle, a start
    where the robot touches something. A refused reset leaves the env as it
    was (the episode in progress goes on, ``np_random`` unchanged). The maps
    start empty (unknown); the first scan (and stereo frame, with
    ``use_sift``) is taken at reset.

    ## Closing

    ``close()`` releases the World (MuJoCo model and data) and the renderer's
    GL context; calling it again does nothing. The env can be reused:
    ``reset()`` builds the World again (``step()`` and ``render()`` before
    that are a ``RuntimeError``).

    ## Episode End

    ``terminated`` when the goal is reached (distance ≤ ``goal_tolerance``,
    ``info["success"]``) or the robot collides (``info["collision"]``).
    ``truncated`` after ``max_steps`` steps: by default the larger of
    ``MIN_EPISODE_STEPS`` (500: 50 s, three crossings of the office at top
    speed) and ``ROUTE_TIME_FACTOR`` (3) times the time the task's shortest
    route takes at top speed, that route measured on the ground truth at
    ``robot_radius`` (``reset``'s ``info["route_length"]``, ``info["max_steps"]``).
    The ids register no ``max_episode_steps``; one given to ``gymnasium.make``
    adds a ``TimeLimit`` on top. Map metrics (``info["metrics"]``) come every
    ``metrics_every`` steps, on the terminating step and on the last step.

    ## Arguments

    | Argument              | Default    | Meaning                                          |
    |-----------------------|------------|--------------------------------------------------|
    | ``scene``             | "office"   | "office", a family (new layout each reset), path |
    | ``fusion``            | "bayes"    | map observed and planned on: "bayes" or "ds"     |
    | ``use_sift``          | True       | SIFT stereo landmarks into both maps             |
    | ``low_band``          | True       | landmarks below the sonar ring kept as obstacles |
    |                       |            | the sonar cannot clear (``World.low_band``)      |
    | ``stereo_every``      | 1          | a stereo frame every k ≥ 1 steps (with SIFT)     |
    | ``camera_obs``        | False      | "left"/"right" images (rendered every step)      |
    | ``map_size``          | 64         | side of the egocentric crop, cells (≥ 2)         |
    | ``map_resolution``    | 0.1        | cell size of maps, ground truth and crop, m      |
    | ``range_sigma_rel``   | None       | sonar range noise σ/r; None: world_config's      |
    | ``dropout_prob``      | None       | sonar dropout probability; None: world_config's  |
    | ``specular_prob``     | None       | specular-miss probability; None: world_config's  |
    | ``world_config``      | None       | a ``sim.WorldConfig`` (None: defaults)           |
    | ``control_dt``        | 0.1        | simulated seconds per step                       |
    | ``metrics_every``     | 50         | map metrics in ``info`` every n ≥ 1 steps        |
    | ``max_steps``         | None       | episode length, steps ≥ 1; None: from the route  |
    | ``goal_tolerance``    | 0.3        | success radius around the goal, m                |
    | ``robot_radius``      | None       | start/goal clearance, autopilot inflation, m     |
    | ``min_goal_distance`` | 2.0        | drawn goals at least this far where possible, m  |
    | ``t_o``               | None       | T_o of the Bayes fusion rule (eq. 4); None: the  |
    |                       |            | ``fusion.Mapper`` default                        |
    | ``sonar_model``       | paper      | sonar inverse model: ``"paper"`` (eqs. (1)–(3))  |
    |                       |            | or ``"calibrated"`` (the measured table; it was  |
    |                       |            | measured on 5 cm cells, the env maps on 10 cm)   |
    | ``progress_weight``   | 1.0        | reward per metre of progress                     |
    | ``goal_reward``       | 10.0       | bonus on reaching the goal                       |
    | ``collision_penalty`` | 10.0       | penalty on a collision                           |
    | ``time_penalty``      | 0.01       | cost per step                                    |
    | ``render_mode``       | None       | None or "rgb_array"                              |

    ``robot_radius`` None is the chassis' circumscribed radius, read from its
    MJCF (:func:`sim.robot_geometry`), so a robot turning in place there
    touches nothing.

    ## Version History

    - v0: initial version (sonarsift 0.1.0).
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        scene: str = "office",
        *,
        fusion: str = "bayes",
        use_sift: bool = True,
        low_band: bool = True,
        stereo_every: int = 1,
        camera_obs: bool = False,
        map_size: int = 64,
        map_resolution: float = 0.1,
        range_sigma_rel: float | None = None,
        dropout_prob: float | None = None,
        specular_prob: float | None = None,
        world_config: WorldConfig | None = None,
        control_dt: float = 0.1,
        metrics_every: int = 50,
        max_steps: int | None = None,
        goal_tolerance: float = 0.3,
        robot_radius: float | None = None,
        min_goal_distance: float = 2.0,
        t_o: float | None = None,
        sonar_model: str = "paper",
        progress_weight: float = 1.0,
        goal_reward: float = 10.0,
        collision_penalty: float = 10.0,
        time_penalty: float = 0.01,
        render_mode: str | None = None,
    ) -> None:
        if not isinstance(scene, str) and not hasattr(scene, "__fspath__"):
            raise ValueError(f"scene must be 'office', a scene family "
                             f"({', '.join(SCENE_FAMILIES)}) or an MJCF path, got {scene!r}")
        if fusion not in _FUSION:
            raise ValueError(f"fusion must be 'bayes' or 'ds', got {fusion!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if world_config is None:
            world_config = WorldConfig()
        elif not isinstance(world_config, WorldConfig):
            raise ValueError(
                f"world_config must be a sim.WorldConfig or None, got {type(world_config).__name__}"
            )
        noise = {}
        for name, value in (("range_sigma_rel", range_sigma_rel), ("dropout_prob", dropout_prob),
                            ("specular_prob", specular_prob)):
            if value is not None:
                noise[name] = _check_number(name, value, low=0.0,
                                            high=None if name == "range_sigma_rel" else 1.0)
        # WorldConfig checks the values again in its own __post_init__.
        self._config = dataclasses.replace(world_config, **noise) if noise else world_config

        self._scene = str(scene)
        self._fusion = fusion
        self._use_sift = bool(use_sift)
        self._low_band = bool(low_band)
        self._stereo_every = _check_int("stereo_every", stereo_every, low=1)
        self._camera_obs = bool(camera_obs)
        self._map_size = _check_int("map_size", map_size, low=2)
        self._res = _check_number("map_resolution", map_resolution, low=0.0, strict=True)
        self._control_dt = _check_number("control_dt", control_dt, low=0.0, strict=True)
        self._metrics_every = _check_int("metrics_every", metrics_every, low=1)
        self._max_steps_arg = None if max_steps is None else _check_int("max_steps", max_steps,
                                                                        low=1)
        self._goal_tol = _check_number("goal_tolerance", goal_tolerance, low=0.0, strict=True)
        if robot_radius is None:
            # The chassis' circumscribed radius, from its MJCF: a robot turning
            # in place with this much clearance touches nothing.
            robot_radius = robot_geometry().circumscribed_radius
        self._robot_radius = _check_number("robot_radius", robot_radius, low=0.0)
        self._min_goal_distance = _check_number("min_goal_distance", min_goal_distance, low=0.0)
        self._t_o = None if t_o is None else _check_number("t_o", t_o, low=0.5, strict=True,
                                                           high=1.0)
        self._w_progress = _check_number("progress_weight", progress_weight)
        self._goal_reward = _check_number("goal_reward", goal_reward)
        self._collision_penalty = _check_number("collision_penalty", collision_penalty)
        self._time_penalty = _check_number("time_penalty", time_penalty)
        self.render_mode = render_mode
        self.metadata = {**type(self).metadata, "render_fps": max(1, round(1.0 / self._control_dt))}

        cfg = self._config
        self._v_max = float(cfg.max_linear_speed)
        self._w_max = float(cfg.max_angular_speed)
        self._r_max = float(cfg.sonar_max_range)
        # The world's scans carry the ring's aperture and ranges: the model
        # holds only how readings become evidence.
        if sonar_model not in INVERSE_MODELS:
            raise ValueError(f"sonar_model must be one of {', '.join(INVERSE_MODELS)}, "
                             f"got {sonar_model!r}")
        self._sonar_model = SonarModel(inverse=sonar_model)

        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        obs_spaces: dict[str, spaces.Space] = {
            "sonar": spaces.Box(0.0, self._r_max, shape=(N_SONARS,), dtype=np.float32),
            "pose": spaces.Box(
                np.array([-POSE_BOUND, -POSE_BOUND, -math.pi], np.float32),
                np.array([POSE_BOUND, POSE_BOUND, math.pi], np.float32),
                dtype=np.float32,
            ),
            "goal": spaces.Box(-2 * POSE_BOUND, 2 * POSE_BOUND, shape=(2,), dtype=np.float32),
            "map": spaces.Box(0.0, 1.0, shape=(self._map_size, self._map_size), dtype=np.float32),
        }
        if self._camera_obs:
            shape = (int(cfg.camera_height), int(cfg.camera_width), 3)
            obs_spaces["left"] = spaces.Box(0, 255, shape=shape, dtype=np.uint8)
            obs_spaces["right"] = spaces.Box(0, 255, shape=shape, dtype=np.uint8)
        self.observation_space = spaces.Dict(obs_spaces)

        # Episode state; the World is built on the first reset (no MuJoCo
        # model, and above all no GL context, in the constructor).
        self._world: World | None = None
        self._grid: _Grid | None = None  # kept across close(): the scene is unchanged
        self._truth: np.ndarray | None = None
        self._spec: GridSpec | None = None
        self._mapper: fusion.Mapper | None = None
        self._goal = np.zeros(2)
        self._steps = 0
        self._limit = MIN_EPISODE_STEPS
        self._episode = 0
        self._dist = 0.0
        self._scan = None
        self._frame = None
        self._frame_step = -1
        self._landmarks: list[Landmarks] = []
        self._map_cache: tuple[int, np.ndarray] | None = None
        #: Path the autopilot currently follows ((N, 2) world metres) or None;
        #: drawn by ``render()``. Any policy may set it.
        self.planned_path: np.ndarray | None = None

    # ------------------------------------------------------------------ API

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode; see the class docstring's *Starting State*.

        Also the way back after :meth:`close`: the World is built again.

        Raises
        ------
        ValueError
            A bad ``seed`` or option (naming it), or a start or goal off the
            map or too near an obstacle. The env is then left as it was: the
            episode in progress (if any) goes on, ``np_random`` is untouched.
        sim.GLUnavailableError
            The env renders and no GL context can be made here (e.g. in a
            process forked after its parent rendered).
        """
        seed = _check_seed(seed)
        wanted = _read_options(options)
        if self._needs_gl:
            _gl.check_not_forked()  # fail here, not hang in the first render
        rng, rng_seed = self._np_random, self._np_random_seed
        rng_state = None if rng is None else rng.bit_generator.state
        try:
            super().reset(seed=seed)
            world_seed = int(self.np_random.integers(2**31 - 1))
            world, grid = self._world_for(world_seed)
            start, goal = self._place(world, grid, wanted)
        except BaseException:
            # Gymnasium keeps the generator in these two attributes; put back
            # the old one, in its old state, so a refused reset changes nothing.
            self._np_random, self._np_random_seed = rng, rng_seed
            if rng is not None:
                rng.bit_generator.state = rng_state
            raise
        if world is not self._world:
            if self._world is not None:
                self._world.close()
            self._world = world
        else:
            world.seed(world_seed)
        self._grid = grid
        self._truth, self._spec = grid.truth, grid.spec
        self._goal = goal
        kw = {} if self._t_o is None else {"t_o": self._t_o}
        if self._low_band:
            kw["low_band"] = world.low_band
        self._mapper = fusion.Mapper(grid.spec, sonar_model=self._sonar_model, **kw)
        self._steps = 0
        route = self._route_length(grid, start, goal)
        if self._max_steps_arg is not None:
            self._limit = self._max_steps_arg
        else:
            drive = route / (self._v_max * self._control_dt) if math.isfinite(route) else 0.0
            self._limit = max(MIN_EPISODE_STEPS, math.ceil(ROUTE_TIME_FACTOR * drive))
        self._episode += 1
        self._landmarks = []
        self._frame = None
        self._frame_step = -1
        self._map_cache = None
        self.planned_path = None
        self._sense()
        self._dist = self._goal_distance()
        info = {"success": False, "collision": False, "distance": self._dist,
                "start": np.asarray(start, np.float64), "goal": self._goal.copy(),
                "route_length": route, "max_steps": self._limit}
        return self._observation(), info

    @staticmethod
    def _route_length(grid: _Grid, start, goal) -> float:
        """Shortest route (m) from start to goal on the ground truth's free space; inf if none."""
        rows, cols = grid.spec.world_to_cell([start[0], goal[0]], [start[1], goal[1]],
                                             check=False)
        if not grid.spec.in_bounds(rows, cols).all():
            return math.inf
        nav = navigation_function(grid.free, grid.spec, (int(rows[1]), int(cols[1])))
        return float(nav[rows[0], cols[0]])

    @property
    def max_steps(self) -> int:
        """Steps the current episode may take before it is truncated (see *Episode End*)."""
        return self._limit

    def step(self, action):
        """Apply one action for ``control_dt`` seconds, sense, map, and score.

        Raises
        ------
        ValueError
            ``action`` is not 2 finite real numbers.
        RuntimeError
            Before the first :meth:`reset`, or after :meth:`close` until the next one.
        """
        self._check_episode("step")
        a = self._check_action(action)
        assert self._world is not None
        self._world.step(float(a[0]) * self._v_max, float(a[1]) * self._w_max,
                         duration=self._control_dt)
        self._steps += 1
        self._sense()
        collision = bool(self._world.collided())
        dist = self._goal_distance()
        success = dist <= self._goal_tol and not collision
        parts = {
            "progress": self._w_progress * (self._dist - dist),
            "goal_bonus": self._goal_reward if success else 0.0,
            "collision": -self._collision_penalty if collision else 0.0,
            "time": -self._time_penalty,
        }
        self._dist = dist
        reward = float(sum(parts.values()))
        terminated = bool(success or collision)
        info: dict[str, Any] = {
            "success": bool(success),
            "collision": collision,
            "distance": dist,
            "reward_parts": parts,
            "landmarks": len(self._landmarks[-1]) if self._landmarks else 0,
        }
        truncated = not terminated and self._steps >= self._limit
        limit = self.spec.max_episode_steps if self.spec is not None else None
        last = terminated or truncated or (limit is not None and self._steps >= limit)
        if last or self._steps % self._metrics_every == 0:
            info["metrics"] = self.map_metrics()
        return self._observation(), reward, terminated, truncated, info

    def render(self):
        """Top-down picture of the selected map with the robot, and the left camera view.

        Returns
        -------
        (H, W, 3) uint8 or None
            With ``render_mode="rgb_array"``: the map (dark = occupied),
            the ground-truth outline (blue), the sonar cones and their echoes
            (green / red), the landmarks of the last stereo frames (orange), the
            planned path (magenta), the goal (cyan) and the robot (yellow), with
            the left camera image beside it (:func:`sim.mapview.draw_map`,
            :func:`sim.mapview.compose_frame`). H and W
            are even, and fixed for a scene. ``None`` without a render mode.

        Raises
        ------
        RuntimeError
            Before the first :meth:`reset`, or after :meth:`close` until the next one.
        """
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; pass render_mode='rgb_array'")
            return None
        self._check_episode("render")
        return self._draw()

    def close(self) -> None:
        """Release the World: its MuJoCo model and data, and its renderer's GL context.

        Safe to call any number of times. The env stays usable: :meth:`reset`
        builds a World again and starts a new episode; :meth:`step` and
        :meth:`render` need that reset first.
        """
        if self._world is not None:
            self._world.close()
            self._world = None
        self._mapper = None
        self._scan = None
        self._frame = None
        self._frame_step = -1
        self._landmarks = []
        self._map_cache = None
        self.planned_path = None

    # ------------------------------------------------------------ accessors

    @property
    def world(self) -> World | None:
        """The current :class:`sim.World` (None before the first reset or after close)."""
        return self._world

    @property
    def control_dt(self) -> float:
        """Simulated seconds each action is held for."""
        return self._control_dt

    @property
    def last_scan(self) -> SonarScan | None:
        """The sonar scan of the latest step (``fusion.SonarScan``; None before a reset)."""
        return self._scan

    @property
    def mapper(self) -> fusion.Mapper | None:
        """The episode's :class:`fusion.Mapper` (both methods' grids; None before a reset)."""
        return self._mapper

    @property
    def map_spec(self) -> GridSpec | None:
        """Grid geometry of the maps and of the ground truth."""
        return self._spec

    @property
    def ground_truth(self) -> np.ndarray | None:
        """Ground-truth occupancy (bool, ``map_spec``'s shape)."""
        return self._truth

    @property
    def goal(self) -> np.ndarray:
        """Goal (x, y), world frame, metres."""
        return self._goal.copy()

    @property
    def fusion(self) -> str:
        """Which fused map is observed and planned on: ``"bayes"`` or ``"ds"``."""
        return self._fusion

    @property
    def speed_limits(self) -> tuple[float, float]:
        """``(max_linear_speed m/s, max_angular_speed rad/s)`` that actions are scaled to."""
        return self._v_max, self._w_max

    @property
    def episode(self) -> int:
        """Number of resets so far (a policy uses it to notice a new episode)."""
        return self._episode

    @property
    def robot_radius(self) -> float:
        """Robot radius used for start/goal clearance, metres."""
        return self._robot_radius

    def pose(self) -> np.ndarray:
        """Return the true robot pose (x, y, θ), float64."""
        if self._world is None:
            raise RuntimeError("no world yet: call reset() first")
        p = np.asarray(self._world.pose(), dtype=np.float64).copy()
        p[2] = _wrap(p[2])
        return p

    def current_map(self) -> np.ndarray:
        """Return the selected fused map over the whole grid, float32 in [0, 1] (read-only).

        P(occupied) of the Bayes fused map (``mapper.bayes_fused()``), or
        BetP(o) of the DS fused map (``pignistic(mapper.ds_fused()[0])``).
        Computed on demand, at most once per step (cached); the observation's
        crop does not need it (:meth:`map_window` computes only its window).
        """
        if self._mapper is None:
            raise RuntimeError("no map yet: call reset() first")
        if self._map_cache is None or self._map_cache[0] != self._steps:
            m = self.map_window(slice(None), slice(None))
            m.setflags(write=False)
            self._map_cache = (self._steps, m)
        return self._map_cache[1]

    def low_map(self) -> np.ndarray | None:
        """Return the obstacles under the sonar ring on the selected method's terms, or None.

        ``fusion.Mapper.low_layer`` of the episode's mapper for ``fusion``
        (None with ``low_band=False``): what the autopilot's guard reads
        beside the echoes.
        """
        self._check_episode("low_map")
        return self._mapper.low_layer(self._fusion)

    def map_window(self, rows: slice, cols: slice) -> np.ndarray:
        """Return the selected fused map over ``grid[rows, cols]``, float32 in [0, 1].

        :meth:`fusion.Mapper.fused_window`: the fusion rules are cell by cell,
        so a window computed alone is bit-identical to the same window of the
        whole map; the per-step crop costs its window instead of the grid.
        """
        assert self._mapper is not None
        m = self._mapper.fused_window(self._fusion, rows, cols)
        return np.clip(np.asarray(m, dtype=np.float32), 0.0, 1.0)

    def map_metrics(self) -> dict[str, dict[str, float]]:
        """Metrics of both methods' maps against the ground truth (``fusion.score_mapper``).

        Returns
        -------
        dict
            ``{name: metrics}`` for ``"bayes_sonar"``, ``"bayes_fused"``,
            ``"ds_sonar"``, ``"ds_fused"`` (and ``"bayes_sift"``, ``"ds_sift"``
            with ``use_sift``), each ``fusion.map_metrics`` over the cells its
            sensors observed; ``"ds_*"`` maps are BetP(o), and their entries
            add ``mean_ignorance`` and ``mean_conflict``.
        """
        if self._mapper is None or self._truth is None:
            raise RuntimeError("no map yet: call reset() first")
        sensors = ("sonar", "sift", "fused") if self._use_sift else ("sonar", "fused")
        return fusion.score_mapper(self._mapper, self._truth, sensors=sensors)

    # ------------------------------------------------------------- internals

    def _check_episode(self, what: str) -> None:
        if self._world is None:
            raise RuntimeError(
                f"OfficeNavEnv.{what}() needs an episode: call reset() first "
                "(after close(), reset() starts a new one)")

    def _check_action(self, action) -> np.ndarray:
        a = _real_vector("action", action, 2, "(v, omega)")
        return np.clip(a, -1.0, 1.0)

    def _world_for(self, world_seed: int) -> tuple[World, _Grid]:
        """Return the World and ground truth for the next episode: the current or new ones.

        A new World (the first reset, after :meth:`close`, every reset of a
        random scene) is not installed here: :meth:`reset` does that once the
        episode's start has been placed in it.
        """
        generated = isinstance(self._scene, str) and self._scene in SCENE_FAMILIES
        if self._world is not None and not generated:
            assert self._grid is not None
            return self._world, self._grid
        world = make_world(self._scene, seed=world_seed, config=self._config)
        if self._grid is not None and not generated:
            return world, self._grid
        truth, spec = world.ground_truth(resolution=self._res)
        truth = np.asarray(truth, dtype=bool)
        return world, _Grid(truth=truth, spec=spec,
                            free=_free_beyond(truth, spec, self._robot_radius),
                            pool=_free_beyond(truth, spec, self._robot_radius + SAMPLE_MARGIN))

    def _place(self, world: World, grid: _Grid, wanted: Mapping[str, Any]):
        """Choose the start and goal and put the robot at the start; undo on failure."""
        reused = world is self._world
        # World.reset overwrites the physics state of the episode in progress:
        # keep an exact copy (contacts included) to put back if this reset fails.
        backup = copy.copy(world.data) if reused else None
        try:
            for attempt in range(20):
                start, goal = self._task(wanted, world, grid)
                try:
                    world.reset(start)
                    return start, goal
                except ValueError as exc:
                    # The grid asks robot_radius of occupied cell centres, up
                    # to half a cell more than of the true surfaces; the World
                    # checks real contacts. A drawn start that touches
                    # something is drawn again, a given one is the caller's error.
                    if wanted["start"] is not None:
                        raise ValueError(f"options['start'] refused: {exc}") from exc
                    if attempt == 19:
                        raise
            raise AssertionError("unreachable")  # the loop returns or raises
        except BaseException:
            if backup is not None:
                mujoco.mj_copyData(world.data, world.model, backup)
            else:
                world.close()
            raise

    def _check_point(self, name: str, xy, grid: _Grid) -> None:
        spec = grid.spec
        x, y = float(xy[0]), float(xy[1])
        if not bool(spec.contains(x, y)):
            xmin, xmax, ymin, ymax = spec.extent
            raise ValueError(
                f"{name} ({x:.3f}, {y:.3f}) is outside the map "
                f"[{xmin:.2f}, {xmax:.2f}] x [{ymin:.2f}, {ymax:.2f}]"
            )
        r, c = spec.world_to_cell(x, y)
        if not grid.free[r, c]:
            if grid.truth[r, c]:
                raise ValueError(f"{name} ({x:.3f}, {y:.3f}) is inside an obstacle")
            clear = float(freespace.clearance_grid(grid.truth, spec)[r, c])
            need = max(0.0, self._robot_radius - 0.5 * spec.resolution)
            raise ValueError(
                f"{name} ({x:.3f}, {y:.3f}) is {clear:.2f} m from an obstacle; robot_radius "
                f"{self._robot_radius} m needs more than {need:.2f} m (clearance is measured "
                "to an occupied cell's edge, half a cell nearer than its centre)")

    def _given(self, wanted: Mapping[str, Any], world: World, grid: _Grid):
        """Return the start and goal the options fix (None where drawn), checked on the scene."""
        start, goal = wanted["start"], wanted["goal"]
        if isinstance(start, str):  # "default", the only name _read_options lets through
            if world.default_start is None:
                raise ValueError("options['start'] 'default': this scene defines no start")
            start = np.asarray(world.default_start, dtype=np.float64)
        if isinstance(goal, str):
            if world.default_goal is None:
                raise ValueError("options['goal'] 'default': this scene defines no goal")
            goal = np.asarray(world.default_goal, dtype=np.float64)
        if start is not None:
            self._check_point("options['start']", start, grid)
            start = np.array([start[0], start[1], _wrap(start[2])])
        if goal is not None:
            self._check_point("options['goal']", goal, grid)
            goal = np.array(goal, dtype=np.float64)
        return start, goal

    def _task(self, wanted: Mapping[str, Any], world: World,
              grid: _Grid) -> tuple[np.ndarray, np.ndarray]:
        """Start pose and goal: given in the options or drawn from ``np_random``."""
        start, goal = self._given(wanted, world, grid)
        if start is not None and goal is not None:
            return start, goal
        rng = self.np_random
        if start is None:
            x, y = freespace.draw_start(grid.free, grid.spec, rng, pool=grid.pool, goal=goal)
            start = np.array([x, y, float(rng.uniform(-math.pi, math.pi))])
        if goal is None:
            goal = np.array(freespace.draw_goal(
                grid.free, grid.spec, start[:2], rng, pool=grid.pool,
                min_distance=self._min_goal_distance, fallback_distance=self._goal_tol))
        return start, goal

    def _sense(self) -> None:
        """One sonar scan into both grids; a stereo frame every k steps (with SIFT)."""
        assert self._world is not None
        assert self._mapper is not None
        self._scan = self._world.sonar()
        self._mapper.add_scan(self._scan)
        stereo_due = self._use_sift and self._steps % self._stereo_every == 0
        if stereo_due or self._camera_obs:
            self._frame = self._stereo()
            self._frame_step = self._steps
        if stereo_due:
            lm = self._mapper.add_stereo(self._frame)
            self._landmarks = [*self._landmarks[-4:], lm]
        # The robot stands here: the cells its chassis covers are free, in both
        # methods alike, so no map ever blocks the robot's own cell.
        x0, x1, y0, y1 = self._world.robot_footprint
        self._mapper.add_footprint(self._world.pose(),
                                   [(x0, y0), (x1, y0), (x1, y1), (x0, y1)])
        self._map_cache = None

    def _stereo(self):
        assert self._world is not None
        _gl.check_not_forked()
        return self._world.stereo()

    @property
    def _needs_gl(self) -> bool:
        """Whether this env will render (SIFT, camera images or ``render()``)."""
        return self._use_sift or self._camera_obs or self.render_mode is not None

    def _goal_distance(self) -> float:
        p = self.pose()
        return float(math.hypot(self._goal[0] - p[0], self._goal[1] - p[1]))

    def _observation(self) -> dict[str, np.ndarray]:
        p = self.pose()
        c, s = math.cos(p[2]), math.sin(p[2])
        dx, dy = self._goal[0] - p[0], self._goal[1] - p[1]
        ranges = np.clip(np.asarray(self._scan.ranges, dtype=np.float32), 0.0, self._r_max)
        obs = {
            "sonar": ranges,
            "pose": np.clip(p, self.observation_space["pose"].low,
                            self.observation_space["pose"].high).astype(np.float32),
            "goal": np.array([c * dx + s * dy, -s * dx + c * dy], dtype=np.float32),
            "map": self._crop(p),
        }
        if self._camera_obs:
            obs["left"] = np.array(self._frame.left, dtype=np.uint8, copy=True)
            obs["right"] = np.array(self._frame.right, dtype=np.uint8, copy=True)
        return obs

    def _crop(self, pose: np.ndarray) -> np.ndarray:
        """Egocentric, heading-aligned crop of the selected map (``mapview.egocentric_crop``).

        Only the grid window under the rotated crop is fused.
        """
        assert self._spec is not None
        n = self._map_size
        window = mapview.crop_window(self._spec, pose, n, self._res)
        if window is None:  # the whole crop is off the map
            return np.full((n, n), mapview.UNKNOWN, np.float32)
        if self._map_cache is not None and self._map_cache[0] == self._steps:
            grid = self._map_cache[1][window]
        else:
            grid = self.map_window(*window)
        return mapview.egocentric_crop(grid, self._spec, pose, n, self._res, window=window)

    # ---------------------------------------------------------------- render

    def _draw(self) -> np.ndarray:
        img = mapview.draw_map(
            self.current_map(), self._spec, truth=self._truth, scan=self._scan,
            landmarks=self._landmarks, path=self.planned_path, goal=self._goal,
            goal_tolerance=self._goal_tol, pose=self.pose(), robot_radius=self._robot_radius)
        # The camera view beside the map, scaled to the map's height.
        if self._frame is None or self._frame_step != self._steps:
            self._frame = self._stereo()
            self._frame_step = self._steps
        return mapview.compose_frame(img, self._frame.left)
