"""Speed of the fusion core: one sonar ring scan into a Bayes and a DS grid, and ds_combine.

Run ``python -m sonarsift.benchmarks.bench_fusion`` (``--quick`` for fewer repeats).
Every kernel is called once before timing, so numba's first-call compile (or
its cache load) is outside the timed part. Medians of repeats.

Cases (400×400 grid at 5 cm, 16-sonar ring at 22.5° spacing, Ψ = 25°, R_max = 5 m):

- "scan": ranges drawn once (seeded) in [1, 5) m with 2 of 16 no-echo readings;
- "scan, worst case": every reading no-echo, i.e. every beam a full 5 m sector.

References measured in the same run: the whole-grid vectorized numpy model
(``fusion.sonar_evidence_dense`` and numpy Bayes/DS updates over the full
grid), and the same numpy code restricted to each beam's window (what numpy
alone gets from the windowing, to separate that from numba's gain).
``ds_combine`` of two 400×400×3 grids is compared with ``np.copyto`` of the
same number of bytes (both input grids into preallocated buffers).

SIFT is timed in ``benchmarks/bench_stereo.py``.
"""

from __future__ import annotations

import math

import numpy as np

from ..fusion import BayesGrid, DSGrid, GridSpec, SonarModel, SonarScan, ds_combine
from ..fusion.sonar import apply_scan, beam_bbox, sonar_evidence_dense
from ._timing import main, median_time

SPEC = GridSpec(origin=(-10.0, -10.0), resolution=0.05, shape=(400, 400))
MODEL = SonarModel()
#: The ring's geometry, which each scan carries (``SonarScan`` field names).
SONAR = dict(aperture=math.radians(25.0), min_range=0.1, max_range=5.0)


def ring_scan(worst: bool = False, seed: int = 0) -> SonarScan:
    """16 transducers on a 0.2 m ring at the grid centre, facing outwards."""
    rng = np.random.default_rng(seed)
    ang = np.arange(16) * (2 * np.pi / 16) + 0.1
    poses = np.stack([0.2 * np.cos(ang), 0.2 * np.sin(ang), ang], axis=1)
    ranges = rng.uniform(1.0, 5.0, 16)
    no_echo = np.zeros(16, bool)
    no_echo[[3, 11]] = True
    if worst:
        no_echo[:] = True
    ranges[no_echo] = SONAR["max_range"]
    return SonarScan(ranges, poses, no_echo=no_echo, **SONAR)


def numpy_scan_update(scan: SonarScan, lo: np.ndarray, masses: np.ndarray, spec: GridSpec,
                      window: bool) -> None:
    """Run the reference: numpy model per beam (whole grid, or the beam's window), numpy updates."""
    half = 0.5 * scan.aperture
    geometry = dict(aperture=scan.aperture, min_range=scan.min_range, max_range=scan.max_range)
    lo_min, lo_max = math.log(0.12 / 0.88), math.log(0.97 / 0.03)
    for n in range(len(scan)):
        pose, r, ne = scan.poses[n], scan.ranges[n], bool(scan.no_echo[n])
        if window:
            r_far = scan.max_range if ne else r + MODEL.epsilon_for(spec)
            r0, r1, c0, c1 = beam_bbox(pose[0], pose[1], pose[2], r_far, half, *spec.origin,
                                        spec.resolution, *spec.shape)
            if r0 > r1:
                continue
            sub = GridSpec((spec.origin[0] + c0 * spec.resolution,
                            spec.origin[1] + r0 * spec.resolution), spec.resolution,
                           (r1 - r0 + 1, c1 - c0 + 1))
            sl = (slice(r0, r1 + 1), slice(c0, c1 + 1))
        else:
            sub, sl = spec, (slice(None), slice(None))
        po, pe = sonar_evidence_dense(MODEL, pose, r, ne, sub, **geometry)
        po = po.astype(np.float64)
        pe = pe.astype(np.float64)
        hit = (po > 0) | (pe > 0)
        p = np.clip(0.5 + 0.5 * (po - pe), 1e-6, 1 - 1e-6)
        lsub = lo[sl]
        lsub[...] = np.where(hit, np.clip(lsub + np.log(p / (1 - p)), lo_min, lo_max), lsub)
        g = masses[sl].astype(np.float64)
        su = 1.0 - po - pe
        no = g[..., 0] * po + g[..., 0] * su + g[..., 2] * po
        nn = g[..., 1] * pe + g[..., 1] * su + g[..., 2] * pe
        nu = g[..., 2] * su
        tot = no + nn + nu
        new = np.stack([no / tot, nn / tot, nu / tot], axis=-1)
        masses[sl] = np.where(hit[..., None], new, g).astype(np.float32)


def bench_scan(worst: bool, repeats: int) -> list[dict]:
    scan = ring_scan(worst)
    label = "scan, worst case (16 no-echo beams)" if worst else "scan (16 beams, 2 no-echo)"

    def fresh():
        return BayesGrid(SPEC), DSGrid(SPEC)

    b, d = fresh()
    n_upd = apply_scan(scan, MODEL, SPEC, bayes=b, ds=d)  # compile / cache load, untimed
    # Bounding-box cells visited (work), for the record.
    t_numba = median_time(lambda s: apply_scan(scan, MODEL, SPEC, bayes=s[0], ds=s[1]),
                           repeats, setup=fresh)

    def fresh_np():
        m = np.zeros((*SPEC.shape, 3), np.float32)
        m[..., 2] = 1
        return np.zeros(SPEC.shape, np.float32), m

    reps_ref = max(3, repeats // 20)
    t_dense = median_time(lambda s: numpy_scan_update(scan, s[0], s[1], SPEC, False),
                           reps_ref, setup=fresh_np)
    t_win = median_time(lambda s: numpy_scan_update(scan, s[0], s[1], SPEC, True),
                         max(5, repeats // 5), setup=fresh_np)
    rate = 2 * n_upd / t_numba / 1e6
    return [
        dict(what=f"{label}: Bayes + DS update, numba", value=t_numba * 1e3, unit="ms",
             reference=t_dense * 1e3, ratio=t_dense / t_numba, target="<= 1.5 ms"),
        dict(what=f"{label}: cell updates/s (2 grids x {n_upd} cells)", value=rate,
             unit="M/s", reference=2 * n_upd / t_dense / 1e6, ratio=t_dense / t_numba,
             target=">= 30 M/s"),
        dict(what=f"{label}: numpy over beam windows (no numba)", value=t_win * 1e3, unit="ms",
             reference=t_numba * 1e3, ratio=t_win / t_numba, target="(numba gain)"),
    ]


def bench_combine(repeats: int) -> list[dict]:
    rng = np.random.default_rng(1)

    def masses():
        m = rng.dirichlet([1.0, 1.0, 1.0], size=SPEC.shape).astype(np.float32)
        return m / m.sum(-1, keepdims=True)

    m1, m2 = masses(), masses()
    out = np.empty_like(m1)
    k = np.empty(SPEC.shape, np.float32)
    ds_combine(m1, m2, out=out, conflict_out=k)  # compile / cache load, untimed
    ds_combine(m1, m2)
    src = np.concatenate([m1.ravel(), m2.ravel()])
    dst = np.empty_like(src)
    np.copyto(dst, src)
    reps = repeats * 2
    t_copy = median_time(lambda: np.copyto(dst, src), reps)
    t_out = median_time(lambda: ds_combine(m1, m2, out=out, conflict_out=k), reps)
    t_alloc = median_time(lambda: ds_combine(m1, m2), reps)
    return [
        dict(what="ds_combine 2 x 400x400x3, preallocated out", value=t_out * 1e3, unit="ms",
             reference=t_copy * 1e3, ratio=t_out / t_copy, target="<= 1.5 x copyto"),
        dict(what="ds_combine 2 x 400x400x3, allocating out", value=t_alloc * 1e3, unit="ms",
             reference=t_copy * 1e3, ratio=t_alloc / t_copy, target="<= 1.5 x copyto"),
    ]


def run(quick: bool = False) -> list[dict]:
    """All timings of the fusion grids (see the module docstring)."""
    repeats = 20 if quick else 200
    rows = bench_scan(False, repeats) + bench_scan(True, repeats) + bench_combine(repeats)
    return rows


if __name__ == "__main__":
    main(run)
