"""The measured SIFT landmark model: binning against brute force, evidence algebra, files.

The references here share no code with ``fusion.stereo`` or
``fusion.stereo_calibration``: footprints are evaluated on every cell of the
grid, rays are a slab test of the segment against every cell's square.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from sonarsift.fusion import (
    BayesGrid,
    DSGrid,
    GridSpec,
    Landmarks,
    Mapper,
    StereoConfig,
    landmark_evidence,
)
from sonarsift.fusion.stereo_calibration import (
    SiftBins,
    SiftCalibration,
    SiftModel,
    accumulate_sift,
    calibrated_landmark_evidence,
    default_sift_calibration,
    fit_sift_calibration,
    landmark_bins,
)

SPEC = GridSpec(origin=(0.0, 0.0), resolution=0.05, shape=(120, 160))
JITTER = 1e-12  # the (1 µm)² the footprint adds to each variance


# --------------------------------------------------------------------------- synthetic frames


def _frame(seed: int, n: int = 25, camera=None) -> Landmarks:
    """Landmarks around a camera, each with the stereo covariance shape: long along the ray."""
    rng = np.random.default_rng(seed)
    cam = np.array([rng.uniform(1.0, 7.0), rng.uniform(1.0, 5.0), 0.3]) if camera is None \
        else np.asarray(camera, float)
    rho = rng.uniform(0.2, 6.6, n)  # some past the default 6 m range edge: unused
    bearing = rng.uniform(-math.pi, math.pi, n)
    pts = np.column_stack([cam[0] + rho * np.cos(bearing), cam[1] + rho * np.sin(bearing),
                           rng.uniform(0.1, 0.9, n)])
    cov = np.zeros((n, 3, 3))
    for i in range(n):
        along, lateral = 0.02 * rho[i] ** 2, 0.002 * rho[i]
        a = bearing[i] + rng.normal(0.0, 0.05)  # not exactly along the ray
        rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        cov[i, :2, :2] = rot @ np.diag([along**2, lateral**2]) @ rot.T
        cov[i, 2, 2] = 1e-4
    return Landmarks(pts, cov, cam, time=float(seed))


def _cells():
    rows, cols = SPEC.shape
    rr, cc = np.divmod(np.arange(rows * cols), cols)
    x0 = SPEC.origin[0] + cc * SPEC.resolution
    y0 = SPEC.origin[1] + rr * SPEC.resolution
    return x0, y0


def _m2_all(p, cov2):
    """Squared Mahalanobis distance of every cell's point nearest to ``p``."""
    x0, y0 = _cells()
    res = SPEC.resolution
    dx = p[0] - np.clip(p[0], x0, x0 + res)
    dy = p[1] - np.clip(p[1], y0, y0 + res)
    prec = np.linalg.inv(cov2 + JITTER * np.eye(2))
    return prec[0, 0] * dx * dx + 2 * prec[0, 1] * dx * dy + prec[1, 1] * dy * dy


def _segment_cells(a, b):
    """Cells whose square the segment a→b passes through the interior of (slab test)."""
    x0, y0 = _cells()
    res = SPEC.resolution
    d = np.asarray(b, float) - np.asarray(a, float)
    lo, hi = np.zeros(x0.size), np.ones(x0.size)
    for k, c0 in ((0, x0), (1, y0)):
        if d[k] == 0.0:
            inside = (c0 < a[k]) & (a[k] < c0 + res)
            lo = np.where(inside, lo, 1.0)
            hi = np.where(inside, hi, 0.0)
            continue
        t0 = (c0 - a[k]) / d[k]
        t1 = (c0 + res - a[k]) / d[k]
        lo = np.maximum(lo, np.minimum(t0, t1))
        hi = np.minimum(hi, np.maximum(t0, t1))
    return np.flatnonzero(lo < hi)


def _reference_bins(lm: Landmarks, bins: SiftBins):
    """Brute-force binning of the module docstring's rules."""
    cam = lm.camera[:2]
    k = bins.mahalanobis_edges[-1]
    hits: dict[int, list] = {}
    rays: dict[int, list] = {}
    n_r = bins.range_edges.size - 1
    for i in range(len(lm)):
        p = lm.points[i, :2]
        rho = float(np.hypot(*(p - cam)))
        rb = int(np.searchsorted(bins.range_edges, rho, side="right")) - 1
        if not 0 <= rb < n_r:
            continue
        m2 = _m2_all(p, lm.cov[i, :2, :2])
        for c in np.flatnonzero(m2 <= k * k):
            hits.setdefault(int(c), []).append((m2[c], rho, i, rb))
        if rho == 0:
            continue
        u_hat = (p - cam) / rho
        x0, y0 = _cells()
        for c in _segment_cells(cam, p):
            centre = np.array([x0[c], y0[c]]) + 0.5 * SPEC.resolution - cam
            u = rho - float(centre @ u_hat)
            rays.setdefault(int(c), []).append((-u, rho, i, rb, u))
    hit_index, hit_bin = [], []
    for c in sorted(hits):
        m2, _, _, rb = min(hits[c])
        mb = min(int(np.searchsorted(bins.mahalanobis_edges, math.sqrt(m2), side="right")) - 1,
                 bins.hit_shape[1] - 1)
        sb = int(np.searchsorted(bins.support_edges, len(hits[c]), side="right")) - 1
        hit_index.append(c)
        hit_bin.append(np.ravel_multi_index((rb, mb, sb), bins.hit_shape))
    ray_index, ray_bin = [], []
    for c in sorted(rays):
        if c in hits:
            continue
        *_, rb, u = min(rays[c])
        ub = int(np.clip(np.searchsorted(bins.offset_edges, u, side="right") - 1, 0,
                         bins.ray_shape[1] - 1))
        ray_index.append(c)
        ray_bin.append(np.ravel_multi_index((rb, ub), bins.ray_shape))
    return (np.array(hit_index, int), np.array(hit_bin, int), np.array(ray_index, int),
            np.array(ray_bin, int))


@pytest.mark.parametrize("seed", range(8))
def test_binning_matches_brute_force(seed):
    # Seed 7's camera is off the grid: its rays enter from outside.
    lm = _frame(seed, camera=(-0.7, 2.0, 0.3) if seed == 7 else None)
    bins = SiftBins()
    got = landmark_bins(lm, SPEC, bins)
    want = _reference_bins(lm, bins)
    assert got.hit_index.size > 0
    assert got.ray_index.size > 0
    # Ties (a cell centre on a bin edge, a segment through a cell corner) are
    # measure-zero under random landmarks, so the two must agree exactly.
    for g, w in zip(got, want, strict=True):
        np.testing.assert_array_equal(g, w)


def test_support_and_the_nearest_landmark_decide_a_shared_cell():
    # Three landmarks in one cell, seen from 2 m: support 3, the nearest one's range.
    cam = np.array([1.0, 3.0, 0.3])
    pts = np.array([[3.01, 3.01, 0.5], [3.02, 3.03, 0.5], [3.04, 3.02, 0.5]])
    cov = np.tile(np.diag([1e-4, 1e-6, 1e-4]), (3, 1, 1))
    bins = SiftBins(range_edges=[0.0, 2.025, 2.5], support_edges=[1, 2, 3])
    b = landmark_bins(Landmarks(pts, cov, cam), SPEC, bins)
    own = SPEC.shape[1] * 60 + 60  # the cell holding all three
    i = int(np.searchsorted(b.hit_index, own))
    assert b.hit_index[i] == own
    rb, mb, sb = np.unravel_index(b.hit_bin[i], bins.hit_shape)
    # Each landmark is in the cell (m = 0); the nearest (ρ = 2.01 m) is in range bin 0.
    assert (rb, mb, sb) == (0, 0, 2)
    # The cell is a hit, so no ray sample there, though every ray ends in it.
    assert own not in b.ray_index


def test_accumulate_counts_every_binned_cell_once_per_frame():
    frames = [_frame(s) for s in range(3)]
    truth = np.zeros(SPEC.shape, bool)
    truth[::3, ::4] = True
    bins = SiftBins()
    hc, ho, rc, ro = accumulate_sift(frames, truth, SPEC, bins)
    want = [np.zeros(bins.hit_shape), np.zeros(bins.hit_shape), np.zeros(bins.ray_shape),
            np.zeros(bins.ray_shape)]
    flat = truth.ravel()
    for lm in frames:
        hi, hb, ri, rbin = _reference_bins(lm, bins)
        for cells, where, c, o in ((hi, hb, want[0], want[1]), (ri, rbin, want[2], want[3])):
            for cell, b in zip(cells, where, strict=True):
                c.reshape(-1)[b] += 1
                o.reshape(-1)[b] += flat[cell]
    for g, w in zip((hc, ho, rc, ro), want, strict=True):
        np.testing.assert_array_equal(g, w)
    with pytest.raises(ValueError, match="truth has shape"):
        accumulate_sift(frames, truth[:-1], SPEC, bins)
    with pytest.raises(ValueError, match="hit_counts must be float64"):
        accumulate_sift(frames, truth, SPEC, bins, (np.zeros(3), ho, rc, ro))


def test_a_wall_seen_head_on_is_occupied_at_the_landmarks_and_free_before_them():
    # A wall along x = 5.0 seen from x = 2: landmarks on its face, truth the wall.
    truth = np.zeros(SPEC.shape, bool)
    truth[:, 100:102] = True
    rng = np.random.default_rng(5)
    frames = []
    for k in range(20):
        cam = np.array([2.0, 1.5 + 0.1 * k, 0.3])
        y = rng.uniform(0.5, 5.5, 15)
        # On the centre line of the wall's first column, x in [5.0, 5.05): the free
        # neighbour's nearest point is 2.5 cm away, m > 0.5 at the σ below.
        pts = np.column_stack([np.full(15, 5.025), y, np.full(15, 0.5)])
        cov = np.zeros((15, 3, 3))
        for i in range(15):
            d = pts[i, :2] - cam[:2]
            a = math.atan2(d[1], d[0])
            rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
            cov[i, :2, :2] = rot @ np.diag([0.03**2, 0.003**2]) @ rot.T
        frames.append(Landmarks(pts, cov, cam))
    cal = fit_sift_calibration([(frames, truth, SPEC)], strength=0.0)
    hit = cal.hit_occupied.sum(axis=(0, 2)) / np.maximum(cal.hit_counts.sum(axis=(0, 2)), 1)
    assert hit[0] == 1.0  # the landmark's own cell is the wall
    ray = cal.ray_occupied.sum(axis=0) / np.maximum(cal.ray_counts.sum(axis=0), 1)
    far = cal.bins.offset_edges[:-1] >= 0.3
    assert np.all(ray[far & (cal.ray_counts.sum(axis=0) > 0)] == 0.0)
    with pytest.raises(ValueError, match="no landmarks"):
        fit_sift_calibration([([], truth, SPEC)])


# --------------------------------------------------------------------------- evidence algebra


def _cal(strength=20.0, discount=1.0):
    bins = SiftBins()
    rng = np.random.default_rng(11)
    hc = rng.integers(0, 400, bins.hit_shape).astype(float)
    rc = rng.integers(0, 400, bins.ray_shape).astype(float)
    return SiftCalibration(bins, hc, np.floor(hc * rng.random(bins.hit_shape)), rc,
                           np.floor(rc * rng.random(bins.ray_shape) ** 3), resolution=0.05,
                           strength=strength, discount=discount)


def _logit(p):
    return np.log(p / (1 - p))


def test_evidence_gives_the_bayes_increment():
    # The grids read (Φ_o, Φ_e) as P_s = ½ + ½(Φ_o − Φ_e); for α = 1 its log-odds is the
    # calibrated increment logit P − logit p₀ (where the cap does not bind).
    cal = _cal()
    ho, he, ro, re = cal.evidence(m_max=1 - 1e-12)
    p0 = cal.prior
    want_p0 = (cal.hit_occupied.sum() + cal.ray_occupied.sum()) / (
        cal.hit_counts.sum() + cal.ray_counts.sum())
    assert p0 == pytest.approx(want_p0)
    for (po, pe), p in zip(((ho, he), (ro, re)), cal.p_occupied(), strict=True):
        ps = 0.5 + 0.5 * (po - pe)
        ok = (ps > 1e-9) & (ps < 1 - 1e-9)
        np.testing.assert_allclose(_logit(ps)[ok], (_logit(p) - _logit(p0))[ok], atol=1e-9)
        assert np.all((po == 0) | (pe == 0))


@pytest.mark.parametrize("alpha", [0.5, 0.1])
def test_discount_scales_the_matched_pair(alpha):
    # α < 1: Shafer's discounting of the masses, P_s − ½ = α (P' − ½), for both tables.
    full = _cal().evidence(m_max=1 - 1e-12)
    part = _cal(discount=alpha).evidence(m_max=1 - 1e-12)
    for f, g in zip(full, part, strict=True):
        np.testing.assert_allclose(g, alpha * f, rtol=1e-12, atol=0)


def test_shrinkage_pulls_sparse_bins_to_the_prior():
    bins = SiftBins()
    hc = np.full(bins.hit_shape, 100.0)
    ho = np.full(bins.hit_shape, 25.0)
    hc[0, 0, 0], ho[0, 0, 0] = 1.0, 1.0  # one sample, occupied
    rc = np.full(bins.ray_shape, 100.0)
    ro = np.full(bins.ray_shape, 25.0)
    cal = SiftCalibration(bins, hc, ho, rc, ro, resolution=0.05, strength=20.0)
    p0 = cal.prior
    hit, _ = cal.p_occupied()
    assert hit[0, 0, 0] == pytest.approx((1 + 20 * p0) / 21)
    assert hit[1, 0, 0] == pytest.approx((25 + 20 * p0) / 120)


def test_calibrated_evidence_is_the_table_at_each_cells_bin_and_matches_both_grids():
    cal = _cal()
    model = SiftModel(inverse="calibrated", calibration=cal)
    lm = _frame(3)
    cfg = StereoConfig(m_max=1 - 1e-6)
    ev = landmark_evidence(lm, SPEC, cfg, model=model)
    b = landmark_bins(lm, SPEC, cal.bins)
    ho, he, ro, re = (np.asarray(a, np.float32).ravel() for a in cal.evidence(1 - 1e-6))
    want = {}
    for cells, where, po, pe in ((b.hit_index, b.hit_bin, ho, he), (b.ray_index, b.ray_bin,
                                                                      ro, re)):
        for c, k in zip(cells, where, strict=True):
            if po[k] != 0 or pe[k] != 0:
                want[int(c)] = (po[k], pe[k])
    assert ev.index.tolist() == sorted(want)
    np.testing.assert_array_equal(ev.phi_o, [want[c][0] for c in sorted(want)])
    np.testing.assert_array_equal(ev.phi_e, [want[c][1] for c in sorted(want)])
    # One frame on fresh grids: Bayes P and DS BetP both equal P_s = ½ + ½(Φ_o − Φ_e).
    bayes = BayesGrid(SPEC, p_min=1e-6, p_max=1 - 1e-4, footprint_error=1e-5)
    ds = DSGrid(SPEC, p_min=0.0, p_max=1.0)  # no clamp: BetP is P_s itself
    bayes.update_cells(ev)
    ds.update_cells(ev)
    ps = 0.5 + 0.5 * (ev.phi_o.astype(float) - ev.phi_e.astype(float))
    np.testing.assert_allclose(bayes.prob().ravel()[ev.index], np.clip(ps, 1e-6, 1 - 1e-4),
                               atol=2e-6)
    np.testing.assert_allclose(ds.pignistic().ravel()[ev.index], ps, atol=2e-6)
    # The Mapper applies the same evidence through its sift_model.
    m = Mapper(SPEC, stereo_config=cfg, sift_model=model)
    m.add_landmarks(lm)
    clamped = DSGrid(SPEC)  # the mapper's grids clamp as the defaults do
    clamped.update_cells(ev)
    np.testing.assert_array_equal(m.ds_sift.pignistic(), clamped.pignistic())


def test_a_bin_at_the_prior_gives_no_evidence_and_the_cap_binds():
    bins = SiftBins()
    hc = np.full(bins.hit_shape, 100.0)
    ho = np.full(bins.hit_shape, 20.0)
    rc = np.full(bins.ray_shape, 100.0)
    ro = np.full(bins.ray_shape, 20.0)
    ho[:, 0, :] = 100.0  # every m = 0 cell occupied
    cal = SiftCalibration(bins, hc, ho, rc, ro, resolution=0.05, strength=0.0)
    model = SiftModel(inverse="calibrated", calibration=cal)
    lm = _frame(4)
    ev = calibrated_landmark_evidence(lm, SPEC, model, m_max=0.9)
    b = landmark_bins(lm, SPEC, bins)
    m0 = np.unravel_index(b.hit_bin, bins.hit_shape)[1] == 0
    # p0 is not 0.2 exactly (the m = 0 bins are all occupied), so the other bins say
    # "a little free"; the m = 0 bins say P = 1, capped at m_max.
    assert set(ev.index[ev.phi_o > 0].tolist()) == set(b.hit_index[m0].tolist())
    assert np.all(ev.phi_o[ev.phi_o > 0] == np.float32(0.9))
    equal = SiftCalibration(bins, hc, np.full(bins.hit_shape, 20.0), rc, ro, resolution=0.05,
                            strength=0.0)
    none = calibrated_landmark_evidence(lm, SPEC, SiftModel("calibrated", equal))
    assert len(none) == 0  # every bin at the prior: nothing to say


# --------------------------------------------------------------------------- the paper model


def _paper_reference(lm: Landmarks, cfg: StereoConfig):
    """The paper model from its definition: Gaussian footprints, stopped free rays, hits win."""
    n = SPEC.shape[0] * SPEC.shape[1]
    occ = np.zeros(n)
    hit = np.zeros(n, bool)
    free = np.zeros(n, bool)
    cam = lm.camera[:2]
    k = cfg.footprint_sigmas
    for i in range(len(lm)):
        p, cov2 = lm.points[i, :2], lm.cov[i, :2, :2]
        m2 = _m2_all(p, cov2)
        inside = m2 <= k * k
        hit |= inside
        occ = np.where(inside, np.maximum(occ, cfg.w_occupied * np.exp(-0.5 * m2)), occ)
        d = p - cam
        length = float(np.hypot(*d))
        u = d / length
        stop = length - cfg.free_stop_sigmas * math.sqrt(max(float(u @ cov2 @ u), 0.0))
        if stop > 0 and cfg.w_free > 0:
            free[_segment_cells(cam, cam + u * stop)] = True
    free &= ~hit
    index = np.flatnonzero(hit | free)
    return index, np.clip(occ[index], 0, cfg.m_max), np.where(free[index], cfg.w_free, 0.0)


@pytest.mark.parametrize("seed", range(4))
def test_the_paper_model_is_unchanged_by_the_model_argument(seed):
    lm = _frame(seed)
    cfg = StereoConfig(w_occupied=0.6, w_free=0.25)
    base = landmark_evidence(lm, SPEC, cfg)
    for ev in (landmark_evidence(lm, SPEC, cfg, model=None),
               landmark_evidence(lm, SPEC, cfg, model=SiftModel()),
               landmark_evidence(lm, SPEC, cfg, model=SiftModel(inverse="paper"))):
        for name in ("index", "phi_o", "phi_e"):
            got, want = getattr(ev, name), getattr(base, name)
            assert got.dtype == want.dtype
            np.testing.assert_array_equal(got, want)
    index, phi_o, phi_e = _paper_reference(lm, cfg)
    np.testing.assert_array_equal(base.index, index)
    np.testing.assert_allclose(base.phi_o, phi_o, rtol=1e-6, atol=0)
    np.testing.assert_array_equal(base.phi_e, phi_e.astype(np.float32))


def test_the_default_mapper_maps_with_the_paper_model():
    lm = _frame(2)
    a, b = Mapper(SPEC), Mapper(SPEC, sift_model=SiftModel(inverse="paper"))
    a.add_landmarks(lm)
    b.add_landmarks(lm)
    ev = landmark_evidence(lm, SPEC)
    ref = BayesGrid(SPEC)
    ref.update_cells(ev)
    np.testing.assert_array_equal(a.bayes_sift.log_odds, ref.log_odds)
    np.testing.assert_array_equal(b.bayes_sift.log_odds, ref.log_odds)
    with pytest.raises(ValueError, match="sift_model must be a SiftModel"):
        Mapper(SPEC, sift_model="calibrated")
    with pytest.raises(ValueError, match="model must be a SiftModel"):
        landmark_evidence(lm, SPEC, model="calibrated")


# --------------------------------------------------------------------------- files


def test_save_load_round_trip(tmp_path):
    cal = dataclasses.replace(_cal(), discount=0.2, provenance={"command": "test"})
    back = SiftCalibration.load(cal.save(tmp_path / "s.json"))
    for name in ("hit_counts", "hit_occupied", "ray_counts", "ray_occupied"):
        np.testing.assert_array_equal(getattr(back, name), getattr(cal, name))
    for name in ("range_edges", "mahalanobis_edges", "support_edges", "offset_edges"):
        np.testing.assert_array_equal(getattr(back.bins, name), getattr(cal.bins, name))
    assert (back.resolution, back.strength, back.discount, back.provenance) == (
        0.05, 20.0, 0.2, {"command": "test"})
    model = SiftModel(inverse="calibrated", calibration=cal)
    again = SiftModel(**json.loads(json.dumps(model.to_dict())))
    np.testing.assert_array_equal(again.table().ray_counts, cal.ray_counts)
    assert SiftModel().to_dict() == {"inverse": "paper"}


@pytest.mark.parametrize(("edit", "message"), [
    (lambda d: d.update(version=99), "version 99"),
    (lambda d: d.update(format="sonarsift-sonar-calibration"), "not a sonarsift SIFT"),
    (lambda d: d.pop("ray_counts"), "malformed"),
    (lambda d: d.update(bins=[1, 2]), "malformed"),
    (lambda d: d["hit_occupied"][0][0].__setitem__(0, 10**9), "hit_occupied exceeds"),
    (lambda d: d["ray_counts"].pop(), "ray_counts has shape"),
    (lambda d: d["ray_counts"][0].__setitem__(0, -1), "finite and >= 0"),
    (lambda d: d["bins"].update(mahalanobis_edges=[0.5, 1.0]), "must start at 0"),
    (lambda d: d["bins"].update(support_edges=[2, 3]), "support_edges"),
    (lambda d: d["bins"].update(offset_edges=[0.0, 0.0]), "strictly increasing"),
    (lambda d: d.update(discount=0.0), "discount must be in"),
    (lambda d: d.update(resolution="5 cm"), "resolution must be a finite number"),
    (lambda d: d.update(provenance=[1]), "provenance must be a dict"),
])
def test_malformed_files_are_named_errors(tmp_path, edit, message):
    d = json.loads(json.dumps(_cal().to_dict()))
    edit(d)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(d))
    with pytest.raises(ValueError, match=message) as info:
        SiftCalibration.load(path)
    assert str(path) in str(info.value)


def test_unreadable_files(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        SiftCalibration.load(tmp_path / "none.json")
    (tmp_path / "t.json").write_text('{"format": "sonarsift-sift-calibration"')
    with pytest.raises(ValueError, match="cannot read SIFT calibration"):
        SiftCalibration.load(tmp_path / "t.json")


def test_model_settings_are_checked():
    cal = _cal()
    with pytest.raises(ValueError, match="inverse must be one of"):
        SiftModel(inverse="learned")
    with pytest.raises(ValueError, match="inverse='calibrated'"):
        SiftModel(calibration=cal)
    with pytest.raises(ValueError, match="must be a SiftCalibration"):
        SiftModel(inverse="calibrated", calibration=[1, 2])
    with pytest.raises(ValueError, match=r"SiftModel\.calibration: not a sonarsift SIFT"):
        SiftModel(inverse="calibrated", calibration={"format": "x"})
    with pytest.raises(ValueError, match="no samples"):
        SiftCalibration(cal.bins, 0 * cal.hit_counts, 0 * cal.hit_counts, 0 * cal.ray_counts,
                        0 * cal.ray_counts, resolution=0.05)


def test_the_shipped_table_is_valid_and_says_where_it_came_from():
    from sonarsift.experiment.calibrate import CALIBRATION_SEED0

    table = default_sift_calibration()
    prov = table.provenance
    assert prov["command"] == "sonarsift calibrate"
    assert prov["layout_seeds"][0] >= CALIBRATION_SEED0
    assert 0 < table.discount <= 1
    assert SiftModel(inverse="calibrated").table() is table
    # What the surveys must show: a landmark's own cell (m < 0.5) is occupied more often
    # than the base rate, a cell a metre or more before it on the line of sight less often.
    hit_share = table.hit_occupied[:, 0].sum() / table.hit_counts[:, 0].sum()
    far = table.bins.offset_edges[:-1] >= 1.0
    ray_share = table.ray_occupied[:, far].sum() / table.ray_counts[:, far].sum()
    assert ray_share < table.prior < hit_share


def test_recorded_settings_give_the_model_back():
    from sonarsift.experiment.record import mapper_kwargs_from_settings

    kwargs = mapper_kwargs_from_settings({"mapper": {"sift_model": {"inverse": "calibrated"}}})
    assert kwargs == {"sift_model": SiftModel(inverse="calibrated")}
    assert mapper_kwargs_from_settings({"mapper": {}}) == {}
    table = _cal().to_dict()
    kwargs = mapper_kwargs_from_settings(
        {"mapper": {"sift_model": {"inverse": "calibrated", "calibration": table}}})
    np.testing.assert_array_equal(kwargs["sift_model"].table().hit_counts, _cal().hit_counts)
    for bad in ({"inverse": "learned"}, {"inverse": "calibrated", "calibration": [1]},
                {"inverse": "calibrated", "calibration": {**table, "bins": {"x": 1}}},
                {"inverse": "calibrated", "calibration": {**table, "strength": "x"}}, [1]):
        with pytest.raises(ValueError, match=r"'mapper\.sift_model'"):
            mapper_kwargs_from_settings({"mapper": {"sift_model": bad}}, source="rec.npz")
