"""How often the autopilot reaches the goal on random office tasks, and what its parts buy.

Runs ``sim.PotentialFieldPolicy`` on ``sonarsift/OfficeNav-v0`` tasks drawn by
``reset(seed=k)``, k = 0 … n−1 (SIFT on, stereo every 3 steps, the env's
episode length: at least 500 steps and three times the shortest route at top
speed, unless ``--max-steps``), on the office or
scene families (``--scenes office corridor maze``), for both fusion methods,
with the full policy and with one part taken out at a time:

* ``full``: the default policy;
* ``no_guard``: ``guard_margin=None`` (no sonar guard);
* ``no_tight``: ``fallbacks=("frontier",)`` (no A* on the tighter inflation);
* ``no_frontier``: ``fallbacks=("astar_tight",)`` (no A* to the reachable cell
  nearest the goal);
* ``no_free``: ``free_footprint=False`` (the robot's own footprint not marked
  free before planning);
* ``straight_line``: ``crossing_cost=0`` (a goal the map cuts off is sought by
  its distance with the map's obstacles ignored, not through the map's weakest
  barrier).

Each row: variant, fusion method, reached / collided / timed out, how many
were reached within 500 steps (the episode length before it followed the
route), and the seeds that did not reach the goal.

Run ``python -m sonarsift.benchmarks.study_autopilot`` (minutes per variant on 2 cores
with 30 tasks; ``--variants full no_guard``, ``--tasks 10``, ``--guard-margin 0.05``,
``--max-steps 2000``).
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor

#: Each variant's switches on :class:`sim.PotentialFieldPolicy`.
VARIANT_SWITCHES = {
    "full": {},
    "no_guard": {"guard_margin": None},
    "no_tight": {"fallbacks": ("frontier",)},
    "no_frontier": {"fallbacks": ("astar_tight",)},
    "no_free": {"free_footprint": False},
    "straight_line": {"crossing_cost": 0.0},
}
VARIANTS = tuple(VARIANT_SWITCHES)


def _episode(job: tuple) -> tuple:
    import gymnasium as gym

    from .. import sim

    variant, fusion, scene, seed, margin, use_sift, max_steps = job
    kwargs = {} if margin is None else {"guard_margin": margin}
    kwargs.update(VARIANT_SWITCHES[variant])
    limit = {} if max_steps is None else {"max_steps": max_steps}
    env = gym.make("sonarsift/OfficeNav-v0", scene=scene, fusion=fusion, use_sift=use_sift,
                   stereo_every=3, **limit)
    try:
        policy = sim.PotentialFieldPolicy(env, **kwargs)
        obs, info = env.reset(seed=seed)
        steps = 0
        while True:
            obs, _, terminated, truncated, info = env.step(policy(obs))
            steps += 1
            if terminated or truncated:
                break
    finally:
        env.close()
    return (variant, fusion, scene, seed, bool(info["success"]), bool(info["collision"]),
            steps)


def run(variants=VARIANTS, tasks: int = 30, workers: int = 2,
        guard_margin: float | None = None, scenes=("office",),
        use_sift: bool = True, max_steps: int | None = None) -> list[dict]:
    """One row per (variant, fusion method); see the module docstring.

    ``guard_margin`` overrides the policy's default margin (not for ``no_guard``);
    ``scenes`` are env scenes (``office`` or scene families: a new layout per
    task), ``tasks`` tasks each; ``max_steps`` overrides the env's episode
    length (to tell a slow drive from a stuck one).
    """
    jobs = [(v, f, sc, k, guard_margin, use_sift, max_steps) for v in variants
            for f in ("bayes", "ds") for sc in scenes for k in range(tasks)]
    # Workers are started fresh (forkserver): a fork after rendering would
    # inherit GL state.
    with ProcessPoolExecutor(workers, mp_context=mp.get_context("forkserver"),
                             max_tasks_per_child=1) as ex:
        results = list(ex.map(_episode, jobs))
    rows = []
    for v in variants:
        for f in ("bayes", "ds"):
            rs = [r for r in results if r[0] == v and r[1] == f]
            rows.append(dict(
                variant=v, fusion=f, tasks=len(rs),
                reached=sum(r[4] for r in rs), collided=sum(r[5] for r in rs),
                timed_out=sum(not r[4] and not r[5] for r in rs),
                reached_500=sum(r[4] and r[6] <= 500 for r in rs),
                failed_seeds=[f"{r[2]}:{r[3]}" for r in rs if not r[4]],
            ))
    return rows


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", nargs="+", choices=VARIANTS, default=list(VARIANTS))
    ap.add_argument("--tasks", type=int, default=30)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--guard-margin", type=float, default=None,
                    help="the sonar guard's margin, metres (default: the policy's)")
    ap.add_argument("--scenes", nargs="+", default=["office"],
                    help="env scenes: office and/or scene families (default: office)")
    ap.add_argument("--no-sift", action="store_true", help="sonar only (no stereo)")
    ap.add_argument("--max-steps", type=int, default=None,
                    help="episode length in steps (default: the env's, from the route)")
    a = ap.parse_args()
    print(f"{'variant':<12} {'fusion':<6} {'reached':>8} {'collided':>9} {'timed out':>10} "
          f"{'in 500':>7}  failed seeds")
    for r in run(a.variants, a.tasks, a.workers, a.guard_margin, a.scenes, not a.no_sift,
                 a.max_steps):
        print(f"{r['variant']:<12} {r['fusion']:<6} {r['reached']:>5}/{r['tasks']:<2} "
              f"{r['collided']:>9} {r['timed_out']:>10} {r['reached_500']:>7}  "
              f"{r['failed_seeds']}")
