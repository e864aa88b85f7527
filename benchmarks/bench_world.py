"""Speed of the simulated world: real-time factor with the sonar at 10 Hz, ms per stereo pair.

Run ``python -m sonarsift.benchmarks.bench_world`` (``--quick`` for a short run). Targets:
real-time factor >= 200 driving with the sonar ring read at 10 Hz
and no rendering (reference: raw ``mj_step`` rate of the same model, as a real-time
factor); <= 16 ms per 320x240 stereo pair with EGL on CPU (reference: one camera
rendered by the same renderer).
"""

from __future__ import annotations

import sys

import mujoco
import numpy as np

from .. import sim
from ..sim import make_world
from ._timing import main, median_time


def run(quick: bool = False) -> list[dict]:
    """Measure the world's speed; one dict per number (a row of ``sonarsift perf``)."""
    repeats = 3 if quick else 7
    sim_seconds = 2.0 if quick else 10.0
    results = []
    with make_world("office", seed=0) as world:
        m, d = world.model, world.data
        rng = np.random.default_rng(0)
        commands = rng.uniform(-1, 1, (int(sim_seconds * 10), 2)) * (0.4, 0.8)

        def drive():
            world.reset()
            for v, w in commands:  # 10 Hz control, one sonar scan each
                world.step(v, w, 0.1)
                world.sonar()

        def raw():
            mujoco.mj_step(m, d, int(sim_seconds / m.opt.timestep))

        t_drive = median_time(drive, repeats, warmup=True)
        world.reset()
        t_raw = median_time(raw, repeats, warmup=True)
        rtf, rtf_raw = sim_seconds / t_drive, sim_seconds / t_raw
        results.append(
            dict(
                what="real-time factor, driving + sonar at 10 Hz (office)",
                value=rtf,
                unit="sim s / wall s",
                reference=rtf_raw,
                ratio=rtf / rtf_raw,
                target=">= 200",
            )
        )
        t_scan = median_time(lambda: [world.sonar() for _ in range(20)], repeats, warmup=True) / 20
        results.append(
            dict(
                what=f"one sonar scan, robot at rest ({len(world.ray_directions) * 16} rays)",
                value=t_scan * 1e3,
                unit="ms",
                reference=None,
                ratio=None,
                target="(info)",
            )
        )
        world.reset()
        world.step(0.0, 0.5, 1.0)
        try:
            world.stereo()
        except sim.GLUnavailableError as exc:
            print(f"stereo skipped: {exc}", file=sys.stderr)
            return results
        frames = 10 if quick else 30

        def pairs():
            return [world.stereo() for _ in range(frames)]

        t_pair = median_time(pairs, repeats, warmup=True) / frames
        def single():
            for _ in range(frames):
                world.render_camera(0)

        t_single = median_time(single, repeats, warmup=True) / frames
        results.append(
            dict(
                what="stereo pair 320x240 (office)",
                value=t_pair * 1e3,
                unit="ms",
                reference=t_single * 1e3,
                ratio=t_pair / t_single,
                target="<= 16 ms",
            )
        )
    return results


if __name__ == "__main__":
    main(run)
