"""Speed of mapping from a ROS 2 bag, in messages per second, against the ``.npz`` replay.

Run ``python -m sonarsift.benchmarks.bench_bag`` (``--quick`` for a shorter drive).
No MuJoCo: a synthetic drive (:func:`synthetic_drive`) circles a 6 m x 4 m
room, a 16-sonar ring reading the walls every 0.1 s (first echo of a
13-ray fan per cone, as ``sim.World.sonar`` reads it; seeded 2 % dropouts
as no echo), with the chassis pose at each scan. It is written once as a
ROS 2 bag (:func:`fusion.write_bag`, MCAP: 16 ``sensor_msgs/Range``, one
``nav_msgs/Odometry``, one ``/tf`` and one ground-truth pose per scan) and
once as an ``.npz`` recording (:func:`fusion.save_recording`).

Rows (medians of repeats; the figure counts every message in the bag):

- "map from bag": :func:`fusion.read_bag` + :func:`fusion.replay`, against
  :func:`fusion.load_recording` + :func:`fusion.replay` of the same drive
  (target: reading the bag costs at most as much as mapping it, i.e. at
  least half the ``.npz`` path's rate);
- "read bag": :func:`fusion.read_bag` alone, against ``load_recording``.

Both paths must give the same maps (the ranges are float32 values, as a
``sensor_msgs/Range`` carries them); the benchmark raises if they differ by
more than 1e-5 anywhere. The SIFT stereo stage is timed in ``bench_stereo.py``.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np

from .. import fusion
from ._timing import main, median_time

ROOM = (0.0, 0.0, 6.0, 4.0)  # xmin, ymin, xmax, ymax, metres
APERTURE = math.radians(25.0)
MIN_RANGE, MAX_RANGE = 0.1, 5.0
#: Acoustic axes of the ring, degrees, front sonars then back ones (a Pioneer-like layout).
RING_DEG = (90, 50, 30, 10, -10, -30, -50, -90, -90, -130, -150, -170, 170, 150, 130, 90)
SCAN_DT = 0.1
SPEC = fusion.GridSpec.from_bounds(-0.5, -0.5, 6.5, 4.5, 0.05)


def ring_mounts() -> np.ndarray:
    """(16, 4, 4) base-from-transducer transforms: axes of RING_DEG, 0.2 m up."""
    out = np.zeros((16, 4, 4))
    for i, deg in enumerate(RING_DEG):
        a = math.radians(deg)
        # Front sonars sit ahead of the axle, back ones behind it.
        x0 = 0.1 if i < 8 else -0.15
        c, s = math.cos(a), math.sin(a)
        out[i] = [[c, -s, 0, x0 + 0.12 * c], [s, c, 0, 0.12 * s], [0, 0, 1, 0.2], [0, 0, 0, 1]]
    return out


def first_echo(x: np.ndarray, y: np.ndarray, theta: np.ndarray, room=ROOM,
               rays: int = 13) -> np.ndarray:
    """Nearest wall of an axis-aligned room within each cone (``rays`` across the aperture)."""
    xmin, ymin, xmax, ymax = room
    a = theta[:, None] + np.linspace(-APERTURE / 2, APERTURE / 2, rays)[None, :]
    dx, dy = np.cos(a), np.sin(a)
    with np.errstate(divide="ignore"):
        tx = np.where(dx > 0, (xmax - x[:, None]) / dx, (xmin - x[:, None]) / dx)
        ty = np.where(dy > 0, (ymax - y[:, None]) / dy, (ymin - y[:, None]) / dy)
    t = np.minimum(np.where(np.isfinite(tx), tx, np.inf), np.where(np.isfinite(ty), ty, np.inf))
    return t.min(axis=1)


def synthetic_drive(n_scans: int, *, seed: int = 0):
    """Drive around the room: return ``(recording, sonar_mounts, (times, world_from_base))``."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_scans) * SCAN_DT
    w = 2 * math.pi / 30.0  # one lap every 30 s
    x, y = 3.0 + 1.6 * np.cos(w * t), 2.0 + 0.9 * np.sin(w * t)
    yaw = np.angle(np.exp(1j * (w * t + math.pi / 2)))
    c, s = np.cos(yaw), np.sin(yaw)
    base = np.zeros((n_scans, 4, 4))
    base[:, 0, 0], base[:, 0, 1], base[:, 1, 0], base[:, 1, 1] = c, -s, s, c
    base[:, 2, 2] = base[:, 3, 3] = 1.0
    base[:, 0, 3], base[:, 1, 3] = x, y
    mounts = ring_mounts()
    world = base[:, None] @ mounts[None]  # (n, 16, 4, 4)
    px, py = world[..., 0, 3], world[..., 1, 3]
    ptheta = np.arctan2(world[..., 1, 0], world[..., 0, 0])
    r = first_echo(px.ravel(), py.ravel(), ptheta.ravel()).reshape(n_scans, 16)
    r = r.astype(np.float32).astype(np.float64)  # what a Range message carries
    no_echo = (r >= MAX_RANGE) | (rng.random(r.shape) < 0.02)
    r = np.where(no_echo, MAX_RANGE, r)
    scans = [fusion.SonarScan(ranges=r[k], poses=np.column_stack([px[k], py[k], ptheta[k]]),
                              aperture=APERTURE, min_range=MIN_RANGE, max_range=MAX_RANGE,
                              no_echo=no_echo[k], time=t[k]) for k in range(n_scans)]
    poses = np.column_stack([t, x, y, yaw])
    rec = fusion.Recording(scans=scans, poses=poses)
    return rec, mounts, (t, base)


def bench(n_scans: int, repeats: int) -> list[dict]:
    """Time both paths on a drive of ``n_scans`` scans; check they give the same maps."""
    rec, mounts, track = synthetic_drive(n_scans)
    model = fusion.SonarModel()  # the scans (and the bag's Range messages) carry the geometry
    with tempfile.TemporaryDirectory() as d:
        bag, npz = Path(d) / "drive", Path(d) / "drive.npz"
        fusion.write_bag(bag, rec, sonar_mounts=mounts, base_track=track)
        fusion.save_recording(npz, rec)
        n_msg = 2 + 2 * len(track[0]) + len(rec.poses) + 16 * n_scans

        def from_bag():
            return fusion.replay(fusion.read_bag(bag), SPEC, sonar_model=model)

        def from_npz():
            return fusion.replay(fusion.load_recording(npz), SPEC, sonar_model=model)

        a, b = from_bag().maps(), from_npz().maps()  # also numba's compile, untimed
        gap = max(float(np.abs(a[k] - b[k]).max()) for k in a)
        if gap > 1e-5:
            raise RuntimeError(f"bag and .npz maps differ by {gap:.3g}")
        t_bag = median_time(from_bag, repeats)
        t_npz = median_time(from_npz, repeats)
        t_read = median_time(lambda: fusion.read_bag(bag), repeats)
        t_load = median_time(lambda: fusion.load_recording(npz), repeats)
    label = f"{n_msg} msgs: {n_scans} scans x 16 Range + odom, tf, pose"
    return [
        dict(what=f"map from bag: read_bag + replay ({label})", value=n_msg / t_bag,
             unit="msg/s", reference=n_msg / t_npz, ratio=t_npz / t_bag,
             target=">= 0.5 x .npz load + replay"),
        dict(what=f"read bag: read_bag alone ({label})", value=n_msg / t_read, unit="msg/s",
             reference=n_msg / t_load, ratio=t_load / t_read,
             target="(reference: load_recording)"),
    ]


def run(quick: bool = False) -> list[dict]:
    """Bag-mapping speed (see the module docstring)."""
    return bench(300 if quick else 1500, 3 if quick else 5)


if __name__ == "__main__":
    main(run)
