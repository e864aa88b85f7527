"""Speed of :class:`sim.OfficeNavEnv`: steps per second in one process and in a vector env.

Three jobs, each timed after its set-up (env made, reset done, first stereo
frame rendered and SIFT warmed up, numba kernels compiled):

1. sonar only: no SIFT, no rendering, both the Bayes and the DS maps updated
   every step, metrics every 50 steps (the default); target ≥ 1000 steps/s;
2. stereo + SIFT every step at 320×240 (sonar too); target ≥ 25 steps/s;
3. ``gymnasium.vector.AsyncVectorEnv`` of 2 workers running job 2's env:
   total steps/s over both workers (reported, no target: on 2 cores the
   workers share the CPUs with the renderer). Timed first, before this
   process renders anything: forking after EGL is initialised can deadlock.

The "reference" of job 1 is the bare ``World.step`` + ``World.sonar`` loop
with the same actions (what the env costs on top of the simulator);
for job 2 the same loop plus ``World.stereo`` (what the env adds on top of
rendering). Actions are a fixed seeded random walk; episodes that terminate
are reset (the reset is outside the timed part only for job 1's warm-up; a
reset inside a timed run is counted, as a user would see it).

Run ``python -m sonarsift.benchmarks.bench_env`` (add ``--quick`` for a short run).
"""

from __future__ import annotations

import statistics
import time

import gymnasium as gym
import numpy as np

from .. import sim
from ._timing import main

CAMERA = {"camera_width": 320, "camera_height": 240}


def _actions(n: int, seed: int = 0) -> np.ndarray:
    # Slow forward drift with turning: stays clear of walls for a while, and
    # episodes that end in a collision are reset inside the loop anyway.
    rng = np.random.default_rng(seed)
    a = np.empty((n, 2), np.float32)
    a[:, 0] = rng.uniform(-0.2, 0.4, n)
    a[:, 1] = rng.uniform(-1.0, 1.0, n)
    return a


def _time_env(env: gym.Env, actions: np.ndarray, repeats: int) -> float:
    """Median steps/s over ``repeats`` runs of ``len(actions)`` steps."""
    rates = []
    for r in range(repeats):
        env.reset(seed=r)
        t0 = time.perf_counter()
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
        rates.append(len(actions) / (time.perf_counter() - t0))
    return statistics.median(rates)


def _time_world(world: sim.World, actions: np.ndarray, repeats: int, *, v_max: float,
                w_max: float, stereo: bool, dt: float = 0.1) -> float:
    rates = []
    start = world.pose()
    for _ in range(repeats):
        world.reset(start)
        t0 = time.perf_counter()
        for a in actions:
            world.step(float(a[0]) * v_max, float(a[1]) * w_max, duration=dt)
            world.sonar()
            if stereo:
                world.stereo()
            if world.collided():
                world.reset(start)
        rates.append(len(actions) / (time.perf_counter() - t0))
    return statistics.median(rates)


def _row(what, value, reference, target):
    return {
        "what": what,
        "value": float(value),
        "unit": "steps/s",
        "reference": None if reference is None else float(reference),
        "ratio": None if reference is None else float(value) / float(reference),
        "target": target,
    }


def _make_stereo_env():
    return gym.make("sonarsift/OfficeNav-v0", use_sift=True, stereo_every=1,
                    world_config=sim.WorldConfig(**CAMERA))


def run(quick: bool = False) -> list[dict]:
    """Measure the three jobs; returns the rows described in the module docstring."""
    rows = []
    repeats = 3 if quick else 5
    n_sonar = 200 if quick else 1000
    n_stereo = 20 if quick else 100

    # 3. AsyncVectorEnv, 2 workers: first, while this process has no GL
    # context: forking a process that has initialised EGL can deadlock the
    # workers (the env itself opens none before its first camera frame).
    envs = gym.vector.AsyncVectorEnv([_make_stereo_env, _make_stereo_env])
    try:
        envs.reset(seed=[0, 1])
        batch = np.stack([_actions(n_stereo, seed=2), _actions(n_stereo, seed=3)], axis=1)
        for a in batch[:5]:
            envs.step(a)
        rates = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            for a in batch:  # autoreset handles finished episodes
                envs.step(a)
            rates.append(2 * len(batch) / (time.perf_counter() - t0))
    finally:
        envs.close()
    async_row = _row("AsyncVectorEnv 2 workers, stereo + SIFT every step, total",
                     statistics.median(rates), None, "reported (2 cores)")

    # 1. sonar only --------------------------------------------------------------
    env = gym.make("sonarsift/OfficeNav-v0", use_sift=False)
    actions = _actions(n_sonar)
    env.reset(seed=0)
    for a in actions[:20]:  # warm-up: numba kernels, caches
        env.step(a)
    env.unwrapped.map_metrics()  # warm-up: its first call imports scipy.stats (slow)
    rate = _time_env(env, actions, repeats)
    world = env.unwrapped.world
    v_max, w_max = env.unwrapped.speed_limits
    ref = _time_world(world, actions, repeats, v_max=v_max, w_max=w_max, stereo=False)
    rows.append(_row("env step, sonar only, both maps (1 process)", rate, ref, ">= 1000 steps/s"))
    env.close()

    # 2. stereo + SIFT every step at 320x240 --------------------------------------
    env = _make_stereo_env()
    actions = _actions(n_stereo, seed=1)
    env.reset(seed=0)
    for a in actions[:5]:  # warm-up: GL context, SIFT
        env.step(a)
    env.unwrapped.map_metrics()
    rate = _time_env(env, actions, repeats)
    world = env.unwrapped.world
    ref = _time_world(world, actions, repeats, v_max=v_max, w_max=w_max, stereo=True)
    rows.append(_row("env step, stereo + SIFT every step 320x240 (1 process)", rate, ref,
                     ">= 25 steps/s"))
    env.close()

    rows.append(async_row)
    return rows


if __name__ == "__main__":
    main(run)
