"""Speed of point-cloud insertion, ``insert_rays``, in rays per second, against OctoMap.

Run ``python -m sonarsift.benchmarks.bench_rays`` (``--quick`` for fewer repeats;
also ``sonarsift perf --only rays``). The scan: a 360° sweep of 20,000 beams
from one origin in a 9 m × 7 m room at 5 cm (180 × 140 cells) with two
pillars, each beam's endpoint where a perfect sensor's ray first meets a wall
(:func:`fusion.cast_rays` on the room's boolean map), beams that meet nothing
within R_max = 5 m reported beyond it (cut at R_max: free cells only), so both
rules of ``insertPointCloud`` run. Rays cross about 100 cells on average.

Rows (medians of repeats; numba's first call, or its cache load, is outside the
timed part; each timed call inserts the same scan into a map that already
holds it, the steady state of mapping one area):

- "BayesGrid.insert_rays" and "DSGrid.insert_rays", each against pyoctomap's
  ``OcTree.insertPointCloud`` of the same 20,000 points (z fixed at the centre
  of one voxel layer, the same resolution and max range) timed in the same
  run; target ≥ 1 × OctoMap's rays/s. pyoctomap is optional: without it the
  reference is left empty and the row says so.
- "cells OctoMap updates that insert_rays also updates": the share of the
  voxels of the layer OctoMap changed that the Bayes grid changed too, and
  the reverse (the two differ only where float32 and float64 round a ray
  through a cell corner differently).
"""

from __future__ import annotations

import math

import numpy as np

from ..fusion import BayesGrid, DSGrid, GridSpec, cast_rays
from ._timing import main, median_time

RES = 0.05
SPEC = GridSpec((0.0, 0.0), RES, (140, 180))  # 9 m x 7 m
N_BEAMS = 20_000
MAX_RANGE = 5.0
ORIGIN = np.array([3.1, 2.9])


def room() -> np.ndarray:
    """Return the room's boolean map: walls one cell thick around the grid, two pillars."""
    occ = np.zeros(SPEC.shape, bool)
    occ[[0, -1], :] = True
    occ[:, [0, -1]] = True
    occ[60:76, 100:112] = True  # pillar at x = 5.0–5.6 m, y = 3.0–3.8 m
    occ[20:30, 30:40] = True  # pillar at x = 1.5–2.0 m, y = 1.0–1.5 m
    return occ


def scan(n_beams: int = N_BEAMS) -> np.ndarray:
    """``(n, 2)`` endpoints of a 360° sweep from ``ORIGIN`` (see the module docstring)."""
    angles = np.linspace(-math.pi, math.pi, n_beams, endpoint=False)
    hits = cast_rays(room(), SPEC, ORIGIN, angles, MAX_RANGE)
    u = np.column_stack([np.cos(angles), np.sin(angles)])
    # A hit's entry point lies on its cell's edge: step a micrometre into the
    # cell, as a real return lies on the surface, not before it. A beam
    # without a return is reported 1 m beyond R_max.
    dist = np.where(hits.hit, hits.distance + 1e-6, MAX_RANGE + 1.0)
    return ORIGIN + u * dist[:, None]


def _octomap():
    try:
        import pyoctomap
    except ImportError:
        return None
    return pyoctomap


def _octomap_layer(tree) -> set[tuple[int, int]]:
    return {(math.floor(leaf.getCoordinate()[1] / RES), math.floor(leaf.getCoordinate()[0] / RES))
            for leaf in tree.begin_leafs()}


def bench(n_beams: int, repeats: int) -> list[dict]:
    """Time both grids' ``insert_rays`` and OctoMap on one scan of ``n_beams`` beams."""
    ends = scan(n_beams)
    label = f"{n_beams} beams at {RES * 100:.0f} cm, R_max {MAX_RANGE:g} m"
    rates = {}
    grids = {}
    for name, cls in (("BayesGrid", BayesGrid), ("DSGrid", DSGrid)):
        grid = cls(SPEC)
        grid.insert_rays(ORIGIN, ends, max_range=MAX_RANGE)  # compile / cache load, untimed
        t = median_time(lambda g=grid: g.insert_rays(ORIGIN, ends, max_range=MAX_RANGE),
                        repeats)
        rates[name] = n_beams / t
        grids[name] = grid
    octomap = _octomap()
    ref = None
    layer = None
    if octomap is not None:
        z = 0.5 * RES
        cloud = np.column_stack([ends, np.full(n_beams, z)])
        origin = np.array([ORIGIN[0], ORIGIN[1], z])
        tree = octomap.OcTree(RES)
        tree.insertPointCloud(cloud, origin, max_range=MAX_RANGE)
        layer = _octomap_layer(tree)
        t = median_time(lambda: tree.insertPointCloud(cloud, origin, max_range=MAX_RANGE),
                        repeats)
        ref = n_beams / t
    target = ">= 1 x OctoMap insertPointCloud" if ref else "(pyoctomap not installed)"
    rows = [dict(what=f"{name}.insert_rays ({label})", value=rates[name], unit="rays/s",
                 reference=ref, ratio=None if ref is None else rates[name] / ref, target=target)
            for name in ("BayesGrid", "DSGrid")]
    if layer is not None:
        r, c = np.nonzero(grids["BayesGrid"].observed)
        ours = set(zip(r.tolist(), c.tolist(), strict=True))
        rows.append(dict(what=f"cells OctoMap updates that insert_rays also updates ({label}; "
                              f"ratio: the reverse share)",
                         value=100.0 * len(ours & layer) / len(layer), unit="%",
                         reference=None, ratio=len(ours & layer) / len(ours),
                         target="100 % up to corner round-off"))
    return rows


def run(quick: bool = False) -> list[dict]:
    """Point-cloud insertion speed (see the module docstring)."""
    return bench(N_BEAMS, 5 if quick else 20)


if __name__ == "__main__":
    main(run)
