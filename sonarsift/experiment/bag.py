"""``sonarsift record --format rosbag2``: a simulated survey written as a ROS 2 bag.

The survey is the one ``record`` drives (:func:`~sonarsift.experiment.survey.run_survey`);
:func:`fusion.write_bag` writes it in the conventions :func:`fusion.read_bag`
reads (docs/formats.md, "ROS bags"). Two things a bag needs are not in a
:class:`fusion.Recording`, and only the simulator knows them:

- **the mounts**: each transducer's and camera's pose in the robot's base
  frame, for ``/tf_static``;
- **the chassis' full pose**: the recording keeps the planar pose (x, y, θ),
  but the chassis rolls and pitches a little on its wheels and caster, and
  the recorded transducer poses include that. Odometry with the full 3-D
  pose composed with fixed mounts gives back the recorded sensor poses to
  rounding; the planar pose alone would not.

A :class:`SensorTap` wraps the world for the survey and, at every sonar and
stereo reading, takes the base body's pose and (once) the mounts from
``World.data`` and :meth:`World.camera_poses`.
"""

from __future__ import annotations

import os

import numpy as np

__all__ = ["BAG_OPTIONS", "BASE_BODY", "SensorTap", "load_for_mapping", "record_bag"]

#: Name of the robot's base body in ``assets/pioneer.xml`` (after ``sim.ROBOT_PREFIX``).
BASE_BODY = "base"


#: Keyword arguments of :func:`fusion.read_bag` that ``sonarsift map`` passes on (its flags).
BAG_OPTIONS = ("sonar_topics", "odom_topic", "stereo", "base_frame")


def load_for_mapping(path, bag: dict | None = None):
    """Read what ``sonarsift map`` maps: an ``.npz`` recording or a ROS bag.

    Parameters
    ----------
    path : path-like
        An ``.npz`` recording, a ROS 1 ``.bag`` or a ROS 2 bag.
    bag : dict, optional
        :func:`fusion.read_bag` options (:data:`BAG_OPTIONS`); ``None`` values
        are left out. Refused for an ``.npz``, which has no topics.

    Returns
    -------
    (Recording, bool)
        The recording, and whether its stereo landmarks are to be detected
        from its images (a bag carries images, not landmarks).
    """
    from .. import fusion

    opts = {k: v for k, v in (bag or {}).items() if v is not None}
    unknown = sorted(set(opts) - set(BAG_OPTIONS))
    if unknown:
        raise ValueError(f"unknown bag options {', '.join(unknown)}")
    if not fusion.is_bag(path):
        if opts:
            flags = ", ".join("--" + k.replace("_", "-") for k in opts)
            verb = "apply" if len(opts) > 1 else "applies"
            raise ValueError(f"{flags} {verb} to ROS bags only; {os.fspath(path)} is not one")
        return fusion.load_recording(path), False
    rec = fusion.read_bag(path, progress=True, **opts)
    return rec, bool(rec.frames)


def _homogeneous(pos: np.ndarray, mat: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.asarray(mat, dtype=np.float64).reshape(3, 3)
    T[:3, 3] = pos
    return T


class SensorTap:
    """A :class:`sim.World` stand-in that logs the base pose and the mounts at each reading.

    Everything but :meth:`sonar` and :meth:`stereo` is the world's own.

    Attributes
    ----------
    times : list of float
        Simulated time of each logged base pose, seconds.
    base_poses : list of (4, 4) ndarray
        World-from-base transform of the chassis at each time.
    sonar_mounts : (16, 4, 4) ndarray or None
        Base-from-transducer transforms (x along the acoustic axis), ring order.
    camera_mounts : (2, 4, 4) ndarray or None
        Base-from-optical-frame transforms of the left and right camera.
    """

    def __init__(self, world) -> None:
        import mujoco

        from ..sim.world import ROBOT_PREFIX, SONAR_NAMES

        self._world = world
        m = world.model
        self._base = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, ROBOT_PREFIX + BASE_BODY)
        self._sites = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, ROBOT_PREFIX + n)
                       for n in SONAR_NAMES]
        if self._base < 0 or min(self._sites) < 0:
            raise ValueError("the world's robot has no base body or sonar sites named as in "
                             "assets/pioneer.xml")
        self.times: list[float] = []
        self.base_poses: list[np.ndarray] = []
        self.sonar_mounts: np.ndarray | None = None
        self.camera_mounts: np.ndarray | None = None

    def __getattr__(self, name: str):
        return getattr(self._world, name)

    def base_pose(self) -> np.ndarray:
        """World-from-base of the chassis as of the last kinematics update."""
        d = self._world.data
        return _homogeneous(d.xpos[self._base], d.xmat[self._base])

    def _log(self, t: float, T: np.ndarray) -> None:
        if not self.times or t != self.times[-1]:
            self.times.append(t)
            self.base_poses.append(T)

    def sonar(self):
        """Read the ring (``World.sonar``), then log the base pose it was read from."""
        scan = self._world.sonar()  # brings the kinematics up to date
        T = self.base_pose()
        self._log(scan.time, T)
        if self.sonar_mounts is None:
            d = self._world.data
            inv = np.linalg.inv(T)
            self.sonar_mounts = np.stack(
                [inv @ _homogeneous(d.site_xpos[s], d.site_xmat[s]) for s in self._sites])
        return scan

    def stereo(self):
        """Render the pair (``World.stereo``), then log the base pose it was taken from."""
        frame = self._world.stereo()  # camera_poses() brings the kinematics up to date
        T = self.base_pose()
        self._log(frame.time, T)
        if self.camera_mounts is None:
            inv = np.linalg.inv(T)
            self.camera_mounts = np.stack([inv @ frame.left_pose, inv @ frame.right_pose])
        return frame

    def final_pose(self) -> None:
        """Log the pose where the drive ended (the recording's last pose row)."""
        import mujoco

        mujoco.mj_kinematics(self._world.model, self._world.data)
        self._log(float(self._world.time), self.base_pose())


def record_bag(out: str, *, scene: str = "office", start=None, seed: int = 0,
               preset: str = "fast", progress: bool = True, no_echo: str | None = None,
               survey: str | None = None, sonar_model: str | None = None,
               sift_model: str | None = None, low_band: bool | None = None) -> dict:
    """Drive the survey and write it to the ROS 2 bag folder ``out`` (MCAP storage).

    The stereo images are always kept: a bag carries images, not landmarks,
    and ``sonarsift map`` detects the landmarks from them again.

    Returns
    -------
    dict
        ``n_scans``, ``n_frames``, ``n_messages``, ``path``, ``survey``.
    """
    from .. import fusion
    from .report import check_writable
    from .survey import get_preset, make_survey_world, run_survey

    pre = get_preset(preset, no_echo=no_echo, survey=survey, sonar_model=sonar_model,
                     sift_model=sift_model, low_band=low_band)
    out = os.fspath(out)
    if os.path.lexists(out):
        # Checked before the drive too, so a survey is not run for nothing.
        raise ValueError(f"cannot write bag {out}: it exists (ROS 2 bags are folders and are "
                         "never overwritten); remove it or choose another name")
    world = make_survey_world(scene, seed=seed, start=start, preset=pre)
    with world:
        if start is None and getattr(world, "default_start", None) is not None:
            world.reset(start=tuple(float(v) for v in world.default_start))
        check_writable(os.path.dirname(os.path.abspath(out)))
        tap = SensorTap(world)
        survey = run_survey(tap, pre, keep_frames=True, progress=progress,
                            settings={"seed": int(seed), "scene_arg": scene})
        tap.final_pose()
    rec = survey.recording
    fusion.write_bag(out, rec, sonar_mounts=tap.sonar_mounts, camera_mounts=tap.camera_mounts,
                     base_track=(np.asarray(tap.times), np.stack(tap.base_poses)))
    # /tf_static and settings, /odom and /tf per base pose, ground truth, ranges, images + infos.
    n_msg = (2 + 2 * len(tap.times) + len(rec.poses) + sum(len(s) for s in rec.scans)
             + 4 * len(rec.frames))
    return {"n_scans": survey.n_scans, "n_frames": survey.n_frames, "n_messages": n_msg,
            "path": out, "survey": survey}
