"""The one survey drive shared by ``reproduce``, ``bench`` and ``record``.

A robot in a :class:`sim.World` follows a survey route with the planner's
:class:`~planner.PathFollower`; every control step it reads the sonar ring,
every few steps the stereo pair, and a :class:`fusion.Mapper` maps live while
a :class:`fusion.Recording` keeps what was measured (so ``sonarsift map`` can
replay it without MuJoCo). Then paths planned on the maps are driven from the
start pose, and collisions are recorded.

Order inside one control step is fixed: ``add_scan`` first, then
``add_landmarks`` (the order :func:`fusion.replay` uses at equal timestamps),
so replaying the recording gives the live maps bit for bit.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "CLOSED_LOOP_MAPS",
    "METHODS",
    "PLAN_MAPS",
    "PRESETS",
    "SENSORS",
    "SURVEY_MODES",
    "DriveResult",
    "Preset",
    "SurveyResult",
    "choose_goal",
    "drive_budget",
    "drive_closed_loop",
    "drive_path",
    "explore_budget",
    "explore_radii",
    "footprint_outline",
    "get_preset",
    "judge_radius",
    "make_survey_world",
    "map_for_planning",
    "plan_and_drive",
    "plan_config",
    "plan_radii",
    "plan_radius",
    "run_survey",
    "steering_map",
    "survey_metrics",
    "survey_route",
    "unknown_share",
]


def plan_radius(world, preset: Preset) -> float:
    """Obstacle inflation of the planner on the estimated maps, metres.

    ``preset.plan_robot_radius`` when set; else the robot's half-width (from
    its MJCF, :class:`sim.RobotGeometry`) plus half a map cell. The follower
    aligns the chassis with the path, so the half-width is what has to fit
    through a gap; half a cell allows for the map's quantisation. Sonar cones
    widen every wall by about a cell on each side, which a larger inflation
    (the circumscribed radius) can turn into closed doors, so this is the
    fallback of :func:`plan_radii`; the MuJoCo drive and the ground-truth
    judging (:func:`judge_radius`) catch any path that it lets too close.
    """
    if preset.plan_robot_radius is not None:
        return float(preset.plan_robot_radius)
    return float(world.robot_geometry.half_width) + 0.5 * float(preset.resolution)


def plan_radii(world, preset: Preset) -> tuple[float, ...]:
    """Inflations the open-loop planner tries on the estimated maps, first to last, metres.

    ``(preset.plan_robot_radius,)`` when set. Else first the circumscribed
    radius plus half a map cell: a path driven blind, with no guard, has to
    leave room for the chassis to turn in place anywhere on it (the follower
    turns to face each leg, and a corner of the chassis swings through the
    circumscribed disc, into a table leg beside a path kept only half a width
    clear). Where that closes the way (a doorway narrowed by the sonar's
    blur), :func:`plan_radius`.
    """
    if preset.plan_robot_radius is not None:
        return (float(preset.plan_robot_radius),)
    tight = plan_radius(world, preset)
    full = float(world.robot_geometry.circumscribed_radius) + 0.5 * float(preset.resolution)
    return (full, tight) if full > tight else (tight,)


def judge_radius(world) -> float:
    """Radius paths are judged with on the ground truth, metres: the robot's half-width.

    A path whose centre line comes within the half-width of an occupied cell
    makes the chassis hit it, however it is turned (``path_collides_truth``);
    the same clearance, plus a margin, is asked of a chosen goal.
    """
    return float(world.robot_geometry.half_width)


#: How a survey drives: "route" follows the scene's own route, "explore"
#: explores with the robot's own sensors and map, "auto" explores where the
#: scene ships no route.
SURVEY_MODES = ("auto", "route", "explore")


@dataclass(frozen=True)
class Preset:
    """Settings trading fidelity for speed.

    Parameters
    ----------
    name : str
        Preset name, recorded in every output.
    resolution : float
        Map and ground-truth cell size, metres.
    camera_width, camera_height : int
        Stereo image size, pixels.
    stereo_every : int
        Read the stereo pair every this many control steps (sonar every step).
    control_dt : float
        Control period, seconds of simulated time per ``World.step``.
    route_spacing : float
        Spacing of the coverage waypoints for scenes without a route, metres.
    max_survey_s : float
        Simulated-time budget of a survey that follows a route, seconds.
    explore_s_per_m2 : float
        Time budget of an exploring survey per square metre of the map's
        extent (see :func:`explore_budget`).
    max_drive_s : float
        Simulated-time budget of driving each planned path, seconds; an
        open-loop drive of a long path gets more (:func:`drive_budget`).
    noise : bool
        Turn the world's seeded sonar noise model on.
    plan_robot_radius : float, optional
        Obstacle inflation of the potential-field planner on the maps, metres;
        None (every preset): derived from the robot (:func:`plan_radius`).
    no_echo : {"skip", "free"}
        How the sonar inverse model uses a reading with no echo
        (``fusion.SonarModel.no_echo``): the default "skip" ignores it; "free"
        clears the cone out to R_max at reduced weight, which erases walls
        whose echoes are lost to specular reflection
        (``python -m sonarsift.benchmarks.study_no_echo``, docs/benchmarks.md).
    survey : {"auto", "route", "explore"}
        How the survey drives (:data:`SURVEY_MODES`).
    bayes_fusion : {"t_o", "logodds", "weighted_logodds"}
        Rule that fuses the Bayes sonar and SIFT grids
        (``fusion.FusionConfig.bayes``); default "logodds" (Bayes' rule for
        independent sensors); "t_o" is the paper's.
    ds_fusion : {"dempster", "discounted"}
        Rule that fuses the DS grids (``fusion.FusionConfig.ds``); default
        Dempster's rule.
    t_o : float
        T_o of the "t_o" rule.
    reliability : (float, float)
        Reliability factors (sonar, SIFT) in [0, 1] of the rules
        "weighted_logodds" and "discounted". An exploring survey steers by
        the fused DS map, so there the DS rule also changes the drive.
    sonar_inverse : {"calibrated", "paper"}
        The sonar inverse model (``fusion.SonarModel.inverse``): the measured
        table that ships with the package (the default; ``sonarsift
        calibrate``, docs/model.md), or the paper's equations.
    sift_inverse : {"calibrated", "paper"}
        The SIFT landmark inverse model (``fusion.SiftModel.inverse``): the
        measured table that ships with the package (the default), or the
        assumed footprint and free-ray weights of ``fusion.StereoConfig``.
    low_band : bool
        Map the stereo landmarks under the sonar ring (``World.low_band``)
        as obstacles the sonar cannot clear (``fusion.Mapper(low_band=...)``),
        and let the safety guard read them (default True; the paper's
        pipeline has no such grids).
    """

    name: str
    resolution: float = 0.05
    camera_width: int = 320
    camera_height: int = 240
    stereo_every: int = 3
    control_dt: float = 0.1
    route_spacing: float = 1.0
    max_survey_s: float = 600.0
    explore_s_per_m2: float = 6.0
    max_drive_s: float = 120.0
    noise: bool = True
    plan_robot_radius: float | None = None
    no_echo: str = "skip"
    survey: str = "auto"
    bayes_fusion: str = "logodds"
    ds_fusion: str = "dempster"
    t_o: float = 0.9
    reliability: tuple[float, float] = (1.0, 1.0)
    sonar_inverse: str = "calibrated"
    sift_inverse: str = "calibrated"
    low_band: bool = True

    def __post_init__(self) -> None:
        from ..fusion.sonar import INVERSE_MODELS
        from ..fusion.stereo_calibration import INVERSE_MODELS as SIFT_MODELS

        if self.sonar_inverse not in INVERSE_MODELS:
            raise ValueError(f"sonar model must be one of {', '.join(INVERSE_MODELS)}, "
                             f"got {self.sonar_inverse!r}")
        if self.sift_inverse not in SIFT_MODELS:
            raise ValueError(f"SIFT model must be one of {', '.join(SIFT_MODELS)}, "
                             f"got {self.sift_inverse!r}")
        # Validated (and normalised: a JSON list becomes a tuple) by the
        # fusion's own config, so a preset cannot hold a rule the Mapper refuses.
        cfg = self.fusion_config()
        object.__setattr__(self, "t_o", cfg.t_o)
        object.__setattr__(self, "reliability", cfg.reliability)
        if self.survey not in SURVEY_MODES:
            raise ValueError(f"survey mode must be one of {', '.join(SURVEY_MODES)}, "
                             f"got {self.survey!r}")
        if self.no_echo not in ("free", "skip"):
            raise ValueError(f"no-echo rule must be 'free' or 'skip', got {self.no_echo!r}")
        if not self.resolution > 0:
            raise ValueError(f"preset resolution must be > 0, got {self.resolution}")
        if self.camera_width < 16 or self.camera_height < 16:
            raise ValueError("preset camera images must be at least 16x16 pixels")
        if self.stereo_every < 1:
            raise ValueError(f"preset stereo_every must be >= 1, got {self.stereo_every}")
        if not self.control_dt > 0:
            raise ValueError(f"preset control_dt must be > 0, got {self.control_dt}")
        if not (self.max_survey_s > 0 and self.max_drive_s > 0 and self.explore_s_per_m2 > 0):
            raise ValueError("preset time budgets must be > 0")
        if not self.route_spacing > 0:
            raise ValueError(f"preset route_spacing must be > 0, got {self.route_spacing}")
        if self.plan_robot_radius is not None and not self.plan_robot_radius >= 0:
            raise ValueError(
                f"preset plan_robot_radius must be >= 0, got {self.plan_robot_radius}")

    def sonar_model(self):
        """Return the ``fusion.SonarModel`` of this preset (inverse model, no-echo rule)."""
        from ..fusion.sonar import SonarModel

        return SonarModel(no_echo=self.no_echo, inverse=self.sonar_inverse)

    def sift_model(self):
        """Return the ``fusion.SiftModel`` of this preset (the SIFT landmark inverse model)."""
        from ..fusion.stereo_calibration import SiftModel

        return SiftModel(inverse=self.sift_inverse)

    def fusion_config(self):
        """Return the ``fusion.FusionConfig`` of this preset's fusion settings."""
        from ..fusion.combine import FusionConfig

        return FusionConfig(bayes=self.bayes_fusion, ds=self.ds_fusion, t_o=self.t_o,
                            reliability=self.reliability)


# "fast" is what CI runs end to end (it must stay well inside a minute on 2
# cores at the paper's 5 cm grid and full-size images, the savings coming
# from a 0.2 s control step and stereo every 4th step, i.e. every 0.8 s of
# driving); "tiny" keeps the test suite's sweeps short; "full"
# reads stereo 4x as often (every 0.2 s).
PRESETS: dict[str, Preset] = {
    "full": Preset("full", resolution=0.05, camera_width=320, camera_height=240, stereo_every=2),
    "fast": Preset(
        "fast", resolution=0.05, camera_width=320, camera_height=240, stereo_every=4,
        control_dt=0.2, route_spacing=1.5, max_survey_s=300.0, max_drive_s=90.0,
    ),
    "tiny": Preset(
        "tiny", resolution=0.1, camera_width=96, camera_height=72, stereo_every=6,
        control_dt=0.25, route_spacing=2.5, max_survey_s=80.0, max_drive_s=60.0,
    ),
}


def get_preset(name: str, *, no_echo: str | None = None, survey: str | None = None,
               bayes_fusion: str | None = None, ds_fusion: str | None = None,
               reliability: tuple[float, float] | None = None,
               sonar_model: str | None = None, sift_model: str | None = None,
               low_band: bool | None = None) -> Preset:
    """Return the preset called ``name`` (``ValueError`` naming the choices otherwise).

    ``no_echo`` overrides the preset's no-echo rule (``"skip"`` or ``"free"``),
    ``survey`` its survey mode (:data:`SURVEY_MODES`), ``bayes_fusion``,
    ``ds_fusion`` and ``reliability`` its fusion rules, ``sonar_model`` and
    ``sift_model`` its inverse models (``"paper"`` or ``"calibrated"``; see
    :class:`Preset`), ``low_band`` whether the landmarks under the sonar
    ring are mapped apart.
    """
    try:
        pre = PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown preset {name!r}; choose one of {sorted(PRESETS)}") from None
    changes = {k: v for k, v in (("no_echo", no_echo), ("survey", survey),
                                 ("bayes_fusion", bayes_fusion), ("ds_fusion", ds_fusion),
                                 ("reliability", reliability),
                                 ("sonar_inverse", sonar_model),
                                 ("sift_inverse", sift_model),
                                 ("low_band", None if low_band is None else bool(low_band)))
               if v is not None}
    return dataclasses.replace(pre, **changes) if changes else pre


def _world_config(preset: Preset):
    """Build a ``sim.WorldConfig`` for ``preset`` (image size, sensor noise).

    The noise's seed is not part of the config: the world is reseeded with the
    run's seed (``World.seed``) after it is built.
    """
    from .. import sim

    changes: dict[str, Any] = {"camera_width": preset.camera_width,
                               "camera_height": preset.camera_height}
    if preset.noise:
        # Mild sonar noise so that seeds differ; off in the world's defaults.
        changes.update(range_sigma_rel=0.01, dropout_prob=0.01, specular_prob=0.02)
    return dataclasses.replace(sim.WorldConfig(), **changes)


def make_survey_world(
    scene: str,
    *,
    seed: int = 0,
    layout_seed: int | None = None,
    start: tuple[float, float, float] | None = None,
    preset: Preset,
):
    """Build the world for a survey.

    Parameters
    ----------
    scene : str
        ``"office"``, ``"random"`` or a path to an MJCF scene file.
    seed : int
        Noise seed of this run.
    layout_seed : int, optional
        Layout seed for ``scene="random"`` (defaults to ``seed``).
    start : (x, y, θ), optional
        Start pose; the scene's default otherwise.
    preset : Preset
        Image size and noise settings.

    Returns
    -------
    sim.World
    """
    from .. import sim

    config = _world_config(preset)
    generated = isinstance(scene, str) and scene in sim.SCENE_FAMILIES
    world_seed = layout_seed if (generated and layout_seed is not None) else seed
    world = sim.make_world(scene, seed=world_seed, start=start, config=config)
    # The layout comes from layout_seed; the sensor noise always from this run's seed.
    world.seed(seed)
    return world


def _connect(truth: np.ndarray, spec, a, b) -> np.ndarray:
    """Return a collision-free polyline from ``a`` to ``b`` on the ground truth (A*).

    The survey follower cuts corners (pure pursuit), so the route keeps more
    than the robot's radius from walls where the layout allows it. Each A*
    path is shortcut by line of sight on the same inflation
    (:func:`planner.shortcut`).
    """
    from .. import planner

    for radius in (0.45, 0.35, 0.28):
        fld = planner.PotentialField(truth, spec, planner.FieldConfig(robot_radius=radius))
        path = planner.astar(fld, spec, a, b)
        if path is not None:
            return planner.shortcut(np.asarray(path, dtype=np.float64), fld)
    return np.asarray([a, b], dtype=np.float64)


def survey_route(world, truth: np.ndarray, spec, start_xy, preset: Preset) -> np.ndarray:
    """Return the survey route: the scene's own, or coverage waypoints on the ground truth.

    The route starts at ``start_xy``; the leg from the start to the scene's
    first waypoint, and every leg between coverage waypoints (which are
    ordered by geodesic distance, not mutually visible), is an A* path on the
    ground truth, so the route never crosses a wall.

    Returns
    -------
    (N, 2) float64
        Waypoints in world coordinates, starting at ``start_xy``.
    """
    start_xy = np.asarray(start_xy[:2], dtype=np.float64)
    route = world.survey_route()
    truth = np.asarray(truth, dtype=bool)
    if route is not None and len(route) > 0:
        route = np.asarray(route, dtype=np.float64).reshape(-1, 2)
        lead = _connect(truth, spec, start_xy, route[0])
        return np.vstack([lead[:-1], route])
    from .. import planner

    wps = np.asarray(
        planner.coverage_waypoints(~truth, spec, (float(start_xy[0]), float(start_xy[1])),
                                   spacing=preset.route_spacing),
        dtype=np.float64,
    ).reshape(-1, 2)
    legs = [start_xy[None, :]]
    prev = start_xy
    for wp in wps:
        if np.hypot(*(wp - prev)) < 1e-9:
            continue
        legs.append(_connect(truth, spec, prev, wp)[1:])
        prev = wp
    return np.vstack(legs)


def choose_goal(truth: np.ndarray, spec, start_xy, rng: np.random.Generator, *,
                robot_radius: float,
                margin: float = 0.15) -> tuple[float, float]:
    """Choose a goal reachable from ``start_xy`` on the ground truth, far from it.

    Drawn (seeded, :func:`planner.draw_goal`) among the reachable cells with
    clearance of at least ``robot_radius + margin`` whose straight-line
    distance from the start is in the top quarter of those cells, so paths
    cross the office.
    """
    from .. import planner

    free = planner.free_for_robot(np.asarray(truth, bool), spec, robot_radius + margin)
    return planner.draw_goal(free, spec, start_xy, rng, far_quantile=0.75)


@dataclass
class SurveyResult:
    """What a survey produced."""

    mapper: Any
    recording: Any
    truth: np.ndarray
    spec: Any
    route: np.ndarray
    trajectory: np.ndarray  # (T, 4) t, x, y, θ
    start: tuple[float, float, float]
    collided: bool
    reached: bool
    n_scans: int
    n_frames: int
    settings: dict = field(default_factory=dict)
    #: The stereo frame whose landmarks spread over the most 0.25 m squares, and
    #: those landmarks (for the world overview figure: a view into a room
    #: rather than a close-up of one wall; kept when the recording drops images).
    sample_frame: Any = None
    sample_landmarks: Any = None


def mapper_settings(mapper) -> dict:
    """JSON-able settings of a Mapper (to rebuild an identical one on replay)."""
    out: dict[str, Any] = {"t_o": float(mapper.t_o), "fusion": mapper.fusion.to_dict()}
    for name in ("sonar_model", "sift_model", "stereo_config"):
        obj = getattr(mapper, name, None)
        if obj is not None and hasattr(obj, "to_dict"):
            out[name] = obj.to_dict()
        elif obj is not None and dataclasses.is_dataclass(obj):
            out[name] = {k: _jsonable(v) for k, v in dataclasses.asdict(obj).items()}
    if mapper.low_band is not None:
        out["low_band"] = [float(v) for v in mapper.low_band]
    return out


def _jsonable(v):
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, tuple):
        return [_jsonable(x) for x in v]
    return v


def _spread(lm) -> int:
    """Return how many distinct 0.25 m squares the landmarks of one frame fall in."""
    pts = np.asarray(lm.points, dtype=np.float64).reshape(-1, 3)
    if len(pts) == 0:
        return 0
    return len(np.unique(np.floor(pts[:, :2] / 0.25).astype(np.int64), axis=0))


def footprint_outline(world) -> np.ndarray:
    """Return the chassis outline in the base frame: ``(4, 2)``, counter-clockwise."""
    x0, x1, y0, y1 = world.robot_footprint
    return np.array([(x0, y0), (x1, y0), (x1, y1), (x0, y1)], dtype=np.float64)


def explore_radii(world, guard_margin: float = 0.03) -> tuple[float, float]:
    """Inflations the exploring robot plans with, from its chassis footprint.

    First the circumscribed radius (it may turn in place anywhere on the
    path), then the half-width plus the guard's margin and half a map cell
    (what must fit through a door whose jambs the sonar blurs): the safety
    guard checks the full footprint on every command.
    """
    from .. import planner

    _, _, y0, y1 = world.robot_footprint
    return planner.footprint_reach(world.robot_footprint), 0.5 * float(y1 - y0) + guard_margin


def resolve_range(world) -> float:
    """Range (m) within which the sonar resolves a gap as wide as the robot.

    A cone of aperture α marks the arc of its first echo, ``2·r·tan(α/2)``
    wide at range r: from farther than ``W / (2·tan(α/2))`` (W the chassis
    width) the echo of one jamb spans a doorway the robot would fit through.
    The exploring robot looks at mapped obstacles next to the unknown from
    within this range before it believes them (``ExploreConfig.resolve_range``).
    """
    _, _, y_min, y_max = world.robot_footprint
    return float(y_max - y_min) / (2.0 * math.tan(0.5 * float(world.config.sonar_aperture)))


def survey_metrics(survey: SurveyResult, half_width: float) -> dict:
    """How the survey went, scored on the ground truth (which never steered it).

    ``coverage`` is the share of the reachable free space (ground-truth cells
    with clearance ≥ ``half_width`` in the start's component) that some
    sensor observed; ``track_min_clearance`` the smallest clearance (m) of the
    driven track's centre on the ground truth.
    """
    from .. import planner

    truth, spec = survey.truth, survey.spec
    free = planner.free_for_robot(truth, spec, half_width)
    reach = planner.reachable_component(free, spec, survey.start[:2])
    observed = np.asarray(survey.mapper.observed("fused"), dtype=bool)
    traj = survey.trajectory
    track = traj[:, 1:3]
    out = {
        "mode": "explore" if "explore" in survey.settings else "route",
        "time_s": float(traj[-1, 0] - traj[0, 0]),
        "distance_m": float(np.hypot(*np.diff(track, axis=0).T).sum()) if len(track) > 1 else 0.0,
        "collision": bool(survey.collided),
        "finished": bool(survey.reached),
        "coverage": float(observed[reach].mean()) if reach.any() else float("nan"),
        "track_min_clearance": float(planner.clearance(track, truth, spec).min()),
    }
    if "explore" in survey.settings:
        out.update({f"explore_{k}": v for k, v in survey.settings["explore"].items()})
    return out


def explore_budget(spec, preset: Preset) -> float:
    """Simulated-time budget (s) of an exploring survey: ``explore_s_per_m2`` × map area.

    The map's extent is what the user gives the robot (the grid it maps on),
    not the free space, which the robot does not know. A single pass at
    ~0.3 m/s that sees a 2 m wide band needs ~1.7 s/m²; turning at frontiers
    and revisits make it several times that, hence the fast preset's 6 s/m².
    Exploration usually ends earlier, when no reachable frontier is left.
    """
    h, w = spec.shape
    return float(preset.explore_s_per_m2 * h * w * spec.resolution**2)


#: Ignorance m(Θ) of the fused DS map at or above which an exploring survey
#: counts a cell as unknown: below it, the evidence in the cell outweighs a
#: tenth of the belief, which one sonar echo or free sweep exceeds.
UNKNOWN_IGNORANCE = 0.9
#: A cell whose BetP(o) lies this close to ½ is undecided: the evidence has
#: not told free from occupied yet, so it may be worth a closer look.
UNDECIDED_BAND = 0.04
#: An undecided cell with at least this much ignorance m(Θ) left is weakly
#: observed (the far end of a long sonar cone) and counts as unknown. One
#: with less is contested: most of its mass is committed, half each way
#: (the blur beside a wall, a doorway that far cones closed and near ones
#: opened), and the same sensors looking again keep it near ½; on revisable
#: (clamped) grids such cells flip across the band as readings come in. A
#: contested cell counts as unknown only where it connects (8-neighbours,
#: through other undecided or unknown cells) to cells of high ignorance:
#: the doorway into an unexplored room, not the blur inside a seen one.
#: Counting every contested cell kept an exploring robot circling inside
#: rooms it had long seen until its time ran out (the families' exploring
#: surveys of ``sonarsift bench --family F --scenes 2 --seeds 2 --preset
#: fast``; docs/benchmarks.md gives the figures).
UNDECIDED_IGNORANCE = 0.5


def steering_map(mapper) -> tuple[np.ndarray, np.ndarray]:
    """Return the live map an exploring survey steers by and its unknown cells.

    The fused Dempster-Shafer BetP(o), and as unknown: the cells whose
    ignorance m(Θ) is still at least :data:`UNKNOWN_IGNORANCE`; the
    undecided cells (BetP within :data:`UNDECIDED_BAND` of ½) with at least
    :data:`UNDECIDED_IGNORANCE`; and the other undecided cells where they
    connect to the first kind. Both methods receive the same measurements
    whichever map steers; DS is the one that says how much is known in a
    cell, not only which way it leans.
    """
    from .. import fusion, planner

    m, _ = mapper.ds_fused()
    betp = fusion.pignistic(m)
    ignorance = m[..., 2]
    unseen = ignorance >= UNKNOWN_IGNORANCE
    undecided = np.abs(betp - 0.5) <= UNDECIDED_BAND
    weak = undecided & (ignorance >= UNDECIDED_IGNORANCE)
    reaches = planner.components_touching(unseen | undecided, unseen)
    unknown = unseen | weak | (undecided & reaches)
    return betp, unknown


def run_survey(
    world,
    preset: Preset,
    *,
    route: np.ndarray | None = None,
    keep_frames: bool = False,
    progress: bool = True,
    settings: dict | None = None,
    desc: str = "survey",
    explore: bool | None = None,
    guard_config=None,
) -> SurveyResult:
    """Drive the survey route, mapping live and recording every measurement.

    Parameters
    ----------
    world : sim.World
        The world, robot at its start pose.
    preset : Preset
        Grid resolution, stereo rate, control period and time budget.
    route : (N, 2), optional
        Waypoints to follow; by default the scene's own survey route.
    explore : bool, optional
        Explore with the robot's own sensors and map (frontier exploration,
        :class:`planner.FrontierExplorer`) instead of following a route;
        default: as ``preset.survey`` says.
    guard_config : planner.GuardConfig, optional
        The exploring robot's safety guard (default: ``planner.GuardConfig()``).
    keep_frames : bool
        Keep the stereo images in the recording.
    progress : bool
        Show a tqdm bar (on a terminal).
    settings : dict, optional
        Extra JSON-able settings stored in the recording.

    Returns
    -------
    SurveyResult
    """
    from tqdm import tqdm

    from .. import fusion, planner

    truth, spec = world.ground_truth(resolution=preset.resolution)
    truth = np.asarray(truth, dtype=bool)
    start = tuple(float(v) for v in world.pose())
    if explore is None:
        explore = preset.survey == "explore" or (
            preset.survey == "auto" and route is None and world.survey_route() is None)
    if not explore and route is None:
        route = survey_route(world, truth, spec, start[:2], preset)
    # The world's scans carry the ring's aperture and ranges; the model is the
    # env's (defaults) with this run's no-echo rule, so the env and the
    # benchmarks map alike.
    mapper = fusion.Mapper(spec, sonar_model=preset.sonar_model(),
                           sift_model=preset.sift_model(), fusion=preset.fusion_config(),
                           low_band=world.low_band if preset.low_band else None)
    if not explore:
        follower = planner.PathFollower(np.asarray(route, dtype=np.float64))
        explorer = None
        budget_s = preset.max_survey_s
    else:
        # No route: explore with the robot's own sensors and map (the ground
        # truth above only scores the survey afterwards).
        full, tight = explore_radii(world)
        _, _, y_min, y_max = world.robot_footprint
        # A frontier as wide as the robot is worth a look: a doorway seen at
        # an angle, or half-blurred by the sonar, shows only part of its width.
        explorer = planner.FrontierExplorer(
            spec, planner.ExploreConfig(robot_radius=full,
                                        tight_radius=tight + 0.5 * spec.resolution,
                                        min_frontier=float(y_max - y_min),
                                        resolve_range=resolve_range(world)),
            world.robot_footprint, guard_config=guard_config)
        follower = None
        budget_s = explore_budget(spec, preset)
    speed_limits = (float(world.config.max_linear_speed), float(world.config.max_angular_speed))
    outline = footprint_outline(world)
    scans, landmarks, frames, poses = [], [], [], []
    sample_frame, sample_lm, sample_spread = None, None, -1
    collided = False
    n_steps = math.ceil(budget_s / preset.control_dt)
    bar = tqdm(total=n_steps, desc=desc, unit="step", disable=None if progress else True,
               leave=False)
    step = 0
    try:
        while step < n_steps and not (follower.reached if explorer is None else explorer.done):
            pose = world.pose()
            t = float(world.time)
            poses.append((t, float(pose[0]), float(pose[1]), float(pose[2])))
            scan = world.sonar()
            mapper.add_scan(scan)
            scans.append(scan)
            if step % preset.stereo_every == 0:
                frame = world.stereo()
                lm = mapper.add_stereo(frame)
                landmarks.append(lm)
                spread = _spread(lm)
                if sample_lm is None or spread > sample_spread:
                    sample_frame, sample_lm, sample_spread = frame, lm, spread
                if keep_frames:
                    frames.append(frame)
            # The robot stands here: the cells its chassis covers are free.
            mapper.add_footprint(pose, outline)
            if explorer is None:
                v, omega = follower.command(pose)
            else:
                live, unknown = steering_map(mapper)
                v, omega = explorer.command(pose, live, unknown, speed_limits=speed_limits,
                                            scan=scan, low_grid=mapper.low_layer("ds"))
            world.step(float(v), float(omega), duration=preset.control_dt)
            collided = collided or bool(world.collided())
            step += 1
            bar.update(1)
    finally:
        bar.close()
    pose = world.pose()
    poses.append((float(world.time), float(pose[0]), float(pose[1]), float(pose[2])))
    mapper.add_footprint(pose, outline)
    traj = np.asarray(poses, dtype=np.float64)
    all_settings = {
        "scene": getattr(world, "scene_name", None),
        "preset": dataclasses.asdict(preset),
        "spec": {"origin": list(spec.origin), "resolution": spec.resolution,
                 "shape": list(spec.shape)},
        "mapper": mapper_settings(mapper),
        "world_config": {k: _jsonable(v) for k, v in dataclasses.asdict(world.config).items()}
        if dataclasses.is_dataclass(getattr(world, "config", None)) else {},
        "start": list(start),
        "footprint": outline.tolist(),
    }
    if settings:
        all_settings.update(settings)
    recording = fusion.Recording(scans=scans, landmarks=landmarks, frames=frames,
                                 poses=traj, settings=all_settings)
    if explorer is not None:
        route = traj[:, 1:3]  # an exploring survey's route is the track it drove
        all_settings["explore"] = {"budget_s": budget_s, **explorer.stats}
    return SurveyResult(
        mapper=mapper, recording=recording, truth=truth, spec=spec,
        route=np.asarray(route, dtype=np.float64), trajectory=traj, start=start,
        collided=collided,
        reached=bool(follower.reached if explorer is None else explorer.done),
        n_scans=len(scans),
        n_frames=len(landmarks), settings=all_settings, sample_frame=sample_frame,
        sample_landmarks=sample_lm,
    )


# --- planning on the maps -------------------------------------------------

#: Maps the paper plans on (Figs. 5–9), in figure order.
PLAN_MAPS = ("bayes_fused", "ds_m_o", "ds_m_e", "ds_m_oe", "ds_fused")


def map_for_planning(name: str, maps: dict[str, np.ndarray]) -> np.ndarray:
    """Return the occupancy-like map (high = obstacle) a planner gets for variant ``name``.

    :func:`sonarsift.fusion.planning_map` decides it (the fusion owns what
    each variant means to a planner); see its table.
    """
    from .. import fusion

    return fusion.planning_map(name, maps)


def plan_config(seed: int, robot_radius: float):
    """Return the planner settings used everywhere: escapes on, seeded, inflation given."""
    from .. import planner

    return planner.PlannerConfig(field=planner.FieldConfig(robot_radius=float(robot_radius)),
                                 seed=int(seed))


def open_loop_plan_config(seed: int, robot_radius: float):
    """:func:`plan_config` with unknown cells as obstacles: for a path driven without replanning.

    A path driven blind must keep to space the sensors saw free: crossing
    cells nobody observed (nav2's ``allow_unknown``, right for a planner that
    replans as it drives) hits whatever was there, and nothing corrects it.
    """
    cfg = plan_config(seed, robot_radius)
    return dataclasses.replace(cfg, field=dataclasses.replace(cfg.field, unknown="obstacle"))


@dataclass
class DriveResult:
    """Driving one planned path in MuJoCo."""

    reached: bool
    collision: bool
    trajectory: np.ndarray  # (T, 3) x, y, θ
    time_s: float


def drive_budget(length: float, speed: float, preset: Preset) -> float:
    """Return the simulated seconds an open-loop drive of a ``length``-metre path gets.

    The larger of ``preset.max_drive_s`` and :data:`sim.ROUTE_TIME_FACTOR`
    times the time the path takes at ``speed`` (the follower's top speed):
    the env's rule for its episodes, counted on the path itself, so a long
    maze path is not cut off by a clock set for a room.
    """
    from .. import sim

    return max(float(preset.max_drive_s), sim.ROUTE_TIME_FACTOR * float(length) / float(speed))


def drive_path(world, path: np.ndarray, start: tuple[float, float, float],
               preset: Preset) -> DriveResult:
    """Drive ``path`` from ``start`` with the PathFollower; record any collision.

    :func:`plan_radius` (the last of :func:`plan_radii`) leaves half a map
    cell beyond the half-width, and plain pure pursuit cuts a corner by
    several centimetres more. With ``FollowerConfig.corner_tolerance`` t the
    robot stays within about 2t of the path (the next arc starts from where
    the last one left it;
    tests/planner/test_follower.py), so t is a quarter cell.

    The drive gets :func:`drive_budget` seconds: the path is known before it
    is driven, so its own length sets the clock.
    """
    from .. import planner

    path = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    world.reset(start=start)
    traj = [tuple(float(v) for v in world.pose())]
    if len(path) < 2:
        return DriveResult(False, False, np.asarray(traj), 0.0)
    fcfg = planner.FollowerConfig(corner_tolerance=0.25 * float(preset.resolution))
    follower = planner.PathFollower(path, fcfg)
    collision = False
    budget = drive_budget(planner.path_length(path), fcfg.max_v, preset)
    n_steps = math.ceil(budget / preset.control_dt)
    for _ in range(n_steps):
        if follower.reached:
            break
        v, omega = follower.command(world.pose())
        world.step(float(v), float(omega), duration=preset.control_dt)
        collision = collision or bool(world.collided())
        traj.append(tuple(float(v) for v in world.pose()))
    return DriveResult(bool(follower.reached), collision, np.asarray(traj),
                       float(world.time))


def plan_and_drive(world, maps: dict, names, spec, truth, start, goal, preset: Preset,
                   *, seed: int = 0, observed: np.ndarray | None = None) -> dict[str, dict]:
    """Plan on each map in ``names``, drive each path, score it against ground truth.

    Returns
    -------
    dict
        Per map name: ``status``, ``reached`` (plan reached the goal and the
        robot got there), ``plan_reached``, ``drive_reached``, ``collision``
        (MuJoCo), ``length_m``, ``length_ratio``, ``min_clearance_m``,
        ``planning_time_s``, ``escapes``, ``unknown_share`` (with
        ``observed``: the share of the path, sampled every half cell, over
        cells no sensor observed), ``plan_radius_m`` (the inflation of the
        :func:`plan_radii` that gave the plan, the last one tried when none
        reached), and the arrays ``path``, ``trajectory``
        (dropped before JSON). The planner takes unknown cells (``FieldConfig.
        unknown_band`` of ½) as obstacles here: the path is driven without
        replanning, so it keeps to observed free space; the closed-loop drive
        (:func:`drive_closed_loop`) lets its plans cross the unknown, as
        nav2's ``allow_unknown``, and replans.
    """
    from .. import planner

    radii = plan_radii(world, preset)
    out = {}
    for name in names:
        grid = map_for_planning(name, maps)
        for radius in radii:
            cfg = open_loop_plan_config(seed, radius)
            res = planner.plan(grid, spec, (start[0], start[1]), (goal[0], goal[1]), cfg)
            if res.reached:
                break
        path = np.asarray(res.path, dtype=np.float64).reshape(-1, 2)
        status = getattr(res.status, "value", str(res.status))
        if len(path) >= 2:
            pm = planner.path_metrics(path, truth, spec, robot_radius=judge_radius(world))
        else:
            pm = {"length_m": 0.0, "length_ratio": float("nan"),
                  "min_clearance_m": float("nan"), "collides": False}
        if bool(res.reached):
            drive = drive_path(world, path, start, preset)
        else:
            drive = DriveResult(False, False, np.asarray([start]), 0.0)
        out[name] = {
            "status": status,
            "plan_reached": bool(res.reached),
            "drive_reached": drive.reached,
            "reached": bool(res.reached) and drive.reached,
            "collision": drive.collision,
            "success": bool(res.reached) and drive.reached and not drive.collision,
            "length_m": float(pm["length_m"]),
            "length_ratio": _f(pm.get("length_ratio")),
            "min_clearance_m": _f(pm.get("min_clearance_m")),
            "path_collides_truth": bool(pm.get("collides", False)),
            "planning_time_s": float(res.time_s),
            "escapes": int(getattr(res, "escapes", 0)),
            "plan_radius_m": float(radius),
            "unknown_share": unknown_share(path, spec, observed),
            "path": path,
            "trajectory": drive.trajectory,
        }
    return out


def unknown_share(path: np.ndarray, spec, observed: np.ndarray | None) -> float:
    """Share of ``path`` (sampled every half cell) over cells no sensor observed; NaN without."""
    from .. import planner

    if observed is None or len(path) < 2:
        return float("nan")
    pts = planner.densify(path, 0.5 * spec.resolution)
    r, c = spec.world_to_cell(pts[:, 0], pts[:, 1], check=False)
    inside = spec.in_bounds(r, c)
    seen = np.zeros(len(pts), bool)
    seen[inside] = np.asarray(observed, bool)[r[inside], c[inside]]
    return float(1.0 - seen.mean())


#: The live map each method's closed-loop drive steers by.
CLOSED_LOOP_MAPS = {"bayes": "bayes_fused", "ds": "ds_fused"}


def drive_closed_loop(world, mapper, method: str, start, goal, preset: Preset, *,
                      seed: int = 0) -> dict:
    """Drive to ``goal`` replanning on the live map of ``method``, mapping as it goes.

    The closed-loop counterpart of :func:`plan_and_drive`: a copy of the
    survey's mapper keeps taking every scan (and stereo frame, at the
    survey's rate) and the robot's footprint, and a
    :class:`planner.GoalNavigator` (the env autopilot's machinery: plan,
    tight A*, frontiers towards the goal, safety guard) steers on the fused
    map of ``method``. The ground truth only scores.

    Returns
    -------
    dict
        ``reached``, ``collision``, ``success``, ``time_s``, ``distance_m``,
        ``steps``, the navigator's ``stats`` and the ``trajectory`` array.
    """
    import copy

    from .. import planner

    mapper = copy.deepcopy(mapper)
    spec = mapper.spec
    world.reset(start=start)
    # Inflate like the env's autopilot: by the circumscribed radius, so the
    # robot may turn in place anywhere on its path (the tight fallback is
    # then about the half-width plus the guard's margin). A barrier the cheapest
    # way to a cut-off goal meets within the sonar's resolve range of a
    # frontier the robot reached is driven through, as the exploring survey does.
    cfg = planner.NavigatorConfig(planner=plan_config(seed, explore_radii(world)[0]),
                                  probe_range=resolve_range(world))
    nav = planner.GoalNavigator(spec, cfg, footprint=world.robot_footprint)
    outline = footprint_outline(world)
    limits = (float(world.config.max_linear_speed), float(world.config.max_angular_speed))
    tol = planner.FollowerConfig().goal_tolerance
    traj = [tuple(float(v) for v in world.pose())]
    collision, reached = False, False
    n_steps = math.ceil(preset.max_drive_s / preset.control_dt)
    step = 0
    for step in range(n_steps):
        pose = world.pose()
        if math.hypot(pose[0] - goal[0], pose[1] - goal[1]) <= tol:
            reached = True
            break
        scan = world.sonar()
        mapper.add_scan(scan)
        if step % preset.stereo_every == 0:
            mapper.add_stereo(world.stereo())
        mapper.add_footprint(pose, outline)
        grid = mapper.planning_map(CLOSED_LOOP_MAPS[method])
        v, omega = nav.command(pose, grid, goal, speed_limits=limits, scan=scan,
                               low_grid=mapper.low_layer(method))
        world.step(float(v), float(omega), duration=preset.control_dt)
        collision = collision or bool(world.collided())
        traj.append(tuple(float(v) for v in world.pose()))
    t = np.asarray(traj)
    return {
        "reached": reached, "collision": collision, "success": reached and not collision,
        "time_s": float(step * preset.control_dt),
        "distance_m": float(np.hypot(*np.diff(t[:, :2], axis=0).T).sum()) if len(t) > 1 else 0.0,
        "steps": int(step), "stats": dict(nav.stats), "trajectory": t,
    }


def _f(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


# --- map variants {method}_{sensors} (fusion.score_mapper scores them) -----

METHODS = ("bayes", "ds")
SENSORS = ("sonar", "sift", "fused")
