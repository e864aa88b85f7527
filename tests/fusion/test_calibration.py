"""The measured sonar inverse model: binning against brute force, evidence algebra, files."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sonarsift.fusion import GridSpec, SonarScan
from sonarsift.fusion.calibration import (
    SonarBins,
    SonarCalibration,
    accumulate_sonar,
    fit_sonar_calibration,
)

APERTURE = math.radians(25.0)


def _cone_bins(scan, k, spec, bins, use_no_echo=True):
    """Plain numpy: the bins of every cell centre in reading k's cone (no shared code).

    Returns ``(inside, rb, qb, ub)`` (cell masks and per-cell bin indices), or None
    when the reading is not used.
    """
    rows, cols = spec.shape
    yy, xx = np.mgrid[0:rows, 0:cols]
    cx = spec.origin[0] + (xx + 0.5) * spec.resolution
    cy = spec.origin[1] + (yy + 0.5) * spec.resolution
    n_r = bins.range_edges.size - 1
    half = 0.5 * scan.aperture
    x, y, th = scan.poses[k]
    if scan.no_echo[k] or scan.ranges[k] >= scan.max_range:
        if not use_no_echo:
            return None
        r, rb, r_far = scan.max_range, n_r, scan.max_range
    else:
        r = scan.ranges[k]
        rb = int(np.searchsorted(bins.range_edges, r, side="right")) - 1
        if r < scan.min_range or not 0 <= rb < n_r:
            return None
        r_far = min(r + bins.offset_edges[-1], scan.max_range)
    dx, dy = cx - x, cy - y
    d = np.hypot(dx, dy)
    phi = np.arctan2(dy * math.cos(th) - dx * math.sin(th), dx * math.cos(th) + dy * math.sin(th))
    inside = (d <= r_far) & (d >= scan.min_range) & (np.abs(phi) <= half) & (d > 0)
    u = d - r
    inside &= u < bins.offset_edges[-1]
    qb = np.minimum(np.searchsorted(bins.bearing_edges, np.abs(phi) / half, side="right") - 1,
                    bins.bearing_edges.size - 2)
    ub = np.clip(np.searchsorted(bins.offset_edges, u, side="right") - 1, 0,
                 bins.offset_edges.size - 2)
    return inside, rb, qb, ub


def _reference(scans, truth, spec, bins):
    """Plain-numpy binning of every cell centre of every cone."""
    counts = np.zeros(bins.shape)
    occ = np.zeros(bins.shape)
    for scan in scans:
        for k in range(len(scan)):
            cone = _cone_bins(scan, k, spec, bins)
            if cone is None:
                continue
            inside, rb, qb, ub = cone
            for i, j in zip(*np.nonzero(inside), strict=True):
                counts[rb, qb[i, j], ub[i, j]] += 1
                occ[rb, qb[i, j], ub[i, j]] += truth[i, j]
    return counts, occ


def _room():
    spec = GridSpec(origin=(0.0, 0.0), resolution=0.05, shape=(80, 120))
    truth = np.zeros(spec.shape, bool)
    truth[:2, :] = truth[-2:, :] = truth[:, :2] = truth[:, -2:] = True
    truth[30:50, 70:74] = True  # a pillar
    return spec, truth


@settings(max_examples=25, deadline=None)
@given(x=st.floats(0.5, 5.5), y=st.floats(0.5, 3.5), th=st.floats(-math.pi, math.pi),
       r=st.floats(0.05, 5.2), echo=st.booleans())
def test_binning_matches_brute_force(x, y, th, r, echo):
    spec, truth = _room()
    scan = SonarScan(ranges=[r], poses=[[x, y, th]], aperture=APERTURE, min_range=0.1,
                     max_range=5.0, no_echo=[not echo])
    bins = SonarBins()
    got_c, got_o = accumulate_sonar([scan], truth, spec, bins)
    want_c, want_o = _reference([scan], truth, spec, bins)
    # A cell centre exactly on a cone edge or an edge of a bin may fall either
    # side in the two implementations; such ties are measure-zero under random
    # poses, so the totals must agree exactly.
    np.testing.assert_array_equal(got_c, want_c)
    np.testing.assert_array_equal(got_o, want_o)


def test_occupied_share_peaks_at_the_echo():
    # A sonar facing a wall 2 m away, many times: the cells at the echo (u ≈ 0 … +0.1)
    # are occupied, the ones well before it free.
    spec, truth = _room()
    # The east wall's face is at x = 5.9 m; the robot looks at it from 1.9–2.0 m.
    scans = [SonarScan(ranges=[1.9 + 0.01 * k], poses=[[4.0 - 0.01 * k, 2.0, 0.0]],
                       aperture=APERTURE, min_range=0.1, max_range=5.0) for k in range(10)]
    bins = SonarBins()
    cal = fit_sonar_calibration([(scans, truth, spec)], bins, strength=0.0)
    p = np.where(cal.counts > 0, cal.occupied / np.maximum(cal.counts, 1), np.nan)
    u_mid = 0.5 * (bins.offset_edges[:-1] + bins.offset_edges[1:])
    r_bin = int(np.searchsorted(bins.range_edges, 1.9, side="right") - 1)
    centre = p[r_bin, 0]
    before = np.nanmax(centre[u_mid < -0.3])
    at = np.nanmax(centre[(u_mid > 0) & (u_mid < 0.1)])
    assert before == 0.0
    assert at == 1.0


def _cal(strength=20.0):
    bins = SonarBins()
    rng = np.random.default_rng(3)
    counts = rng.integers(0, 400, bins.shape).astype(float)
    occupied = np.floor(counts * rng.random(bins.shape))
    return SonarCalibration(bins=bins, counts=counts, occupied=occupied, aperture=APERTURE,
                            min_range=0.1, max_range=5.0, resolution=0.05, strength=strength)


def test_evidence_gives_the_bayes_increment():
    # The grids turn (Φ_o, Φ_e) into P_s = ½ + ½(Φ_o − Φ_e); its log-odds must be the
    # calibrated increment logit P − logit p₀ (where the cap m_max does not bind).
    cal = _cal()
    phi_o, phi_e = cal.evidence(m_max=1 - 1e-12)
    ps = 0.5 + 0.5 * (phi_o - phi_e)
    p = cal.p_occupied()
    p0 = cal.prior
    want = np.log(p / (1 - p)) - math.log(p0 / (1 - p0))
    ok = (ps > 1e-9) & (ps < 1 - 1e-9)
    np.testing.assert_allclose(np.log(ps / (1 - ps))[ok], want[ok], atol=1e-9)
    assert np.all((phi_o == 0) | (phi_e == 0))


def test_a_bin_at_the_prior_is_no_evidence_and_shrinkage_pulls_to_it():
    bins = SonarBins()
    counts = np.full(bins.shape, 100.0)
    occupied = np.full(bins.shape, 25.0)
    occupied[0, 0, 0] = 100.0  # one extreme bin
    counts[1, 0, 0], occupied[1, 0, 0] = 1.0, 1.0  # one sample, occupied
    cal = SonarCalibration(bins=bins, counts=counts, occupied=occupied, aperture=APERTURE,
                           min_range=0.1, max_range=5.0, resolution=0.05, strength=20.0)
    p0 = cal.prior
    phi_o, _phi_e = cal.evidence()
    p = cal.p_occupied()
    assert p[1, 0, 0] == pytest.approx((1 + 20 * p0) / 21)
    assert p[0, 0, 0] == pytest.approx((100 + 20 * p0) / 120)
    assert phi_o[2, 0, 0] == pytest.approx(
        max(0.0, 2 / (1 + math.exp(-(math.log(0.25 / 0.75) - math.log(p0 / (1 - p0))))) - 1))


def test_save_load_round_trip(tmp_path):
    cal = _cal()
    path = cal.save(tmp_path / "s.json")
    back = SonarCalibration.load(path)
    np.testing.assert_array_equal(back.counts, cal.counts)
    np.testing.assert_array_equal(back.occupied, cal.occupied)
    for k in ("aperture", "min_range", "max_range", "resolution", "strength"):
        assert getattr(back, k) == getattr(cal, k)
    np.testing.assert_array_equal(back.bins.offset_edges, cal.bins.offset_edges)


@pytest.mark.parametrize(("edit", "message"), [
    (lambda d: d.update(version=99), "version 99"),
    (lambda d: d.update(format="x"), "not a sonarsift sonar calibration"),
    (lambda d: d.pop("counts"), "malformed"),
    (lambda d: d["occupied"][0][0].__setitem__(0, 10**9), "exceeds counts"),
    (lambda d: d["bins"].update(bearing_edges=[0, 0.5]), "from 0 to 1"),
    (lambda d: d["sonar"].update(aperture=4.0), "aperture"),
])
def test_malformed_files_are_named_errors(tmp_path, edit, message):
    d = _cal().to_dict()
    edit(d)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(d))
    with pytest.raises(ValueError, match=message):
        SonarCalibration.load(path)


def test_unreadable_files(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        SonarCalibration.load(tmp_path / "none.json")
    (tmp_path / "t.json").write_text("{trunc")
    with pytest.raises(ValueError, match="cannot read calibration"):
        SonarCalibration.load(tmp_path / "t.json")


def test_fit_refuses_mixed_sonars_and_nothing():
    spec, truth = _room()
    a = SonarScan(ranges=[1.0], poses=[[1, 1, 0]], aperture=APERTURE, min_range=0.1,
                  max_range=5.0)
    b = SonarScan(ranges=[1.0], poses=[[1, 1, 0]], aperture=0.3, min_range=0.1, max_range=5.0)
    with pytest.raises(ValueError, match="different sonars"):
        fit_sonar_calibration([([a, b], truth, spec)])
    with pytest.raises(ValueError, match="no scans"):
        fit_sonar_calibration([([], truth, spec)])
    with pytest.raises(ValueError, match="truth has shape"):
        accumulate_sonar([a], truth[:-1], spec, SonarBins())


# --------------------------------------------------------------------------- the table model

from sonarsift.fusion import BayesGrid, DSGrid, SonarModel  # noqa: E402
from sonarsift.fusion.sonar import scan_evidence, sonar_evidence  # noqa: E402


def _lookup_reference(cal, model, scan, spec):
    """Plain-numpy evidence of the table model: each cone cell's bin, looked up."""
    phi_o_t, phi_e_t = cal.evidence(model.m_max)
    out = []
    for k in range(len(scan)):
        cone = _cone_bins(scan, k, spec, cal.bins, use_no_echo=model.no_echo == "free")
        if cone is None:
            continue
        inside, rb, qb, ub = cone
        po = np.where(inside, phi_o_t[rb, qb, ub], 0)
        pe = np.where(inside, phi_e_t[rb, qb, ub], 0)
        keep = (po != 0) | (pe != 0)
        out.append((np.flatnonzero(keep), po.ravel()[keep.ravel()].astype(np.float32),
                    pe.ravel()[keep.ravel()].astype(np.float32)))
    return out


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31), no_echo=st.sampled_from(["skip", "free"]))
def test_table_model_evidence_matches_the_lookup(seed, no_echo):
    rng = np.random.default_rng(seed)
    spec, _ = _room()
    cal = _cal()
    model = SonarModel(inverse="calibrated", calibration=cal, no_echo=no_echo)
    n = 4
    poses = np.column_stack([rng.uniform(0.5, 5.5, n), rng.uniform(0.5, 3.5, n),
                             rng.uniform(-math.pi, math.pi, n)])
    ranges = rng.uniform(0.0, 5.5, n)
    scan = SonarScan(ranges=ranges, poses=poses, aperture=APERTURE, min_range=0.1, max_range=5.0)
    index, phi_o, phi_e = scan_evidence(scan, model, spec)
    want = _lookup_reference(cal, model, scan, spec)
    w_index = np.concatenate([w[0] for w in want]) if want else np.zeros(0, int)
    # Beam after beam; within a beam the kernel walks rows then columns (C order).
    np.testing.assert_array_equal(index, w_index)
    np.testing.assert_array_equal(phi_o, np.concatenate([w[1] for w in want]) if want else [])
    np.testing.assert_array_equal(phi_e, np.concatenate([w[2] for w in want]) if want else [])
    # The single-reading API gives the same cells and values.
    for k in range(n):
        one = SonarScan(ranges=ranges[k:k + 1], poses=poses[k:k + 1], aperture=APERTURE,
                        min_range=0.1, max_range=5.0)
        be = sonar_evidence(model, poses[k], ranges[k], ranges[k] >= 5.0, spec,
                            aperture=APERTURE, min_range=0.1, max_range=5.0)
        got = np.zeros(spec.shape, np.float32)
        if be.phi_o.size:
            got[be.window] = be.phi_o
        ref = np.zeros(spec.shape[0] * spec.shape[1], np.float32)
        for idx, po, _ in _lookup_reference(cal, model, one, spec):
            ref[idx] = po
        np.testing.assert_array_equal(got.ravel(), ref)


def test_one_reading_adds_the_calibrated_log_odds_to_both_grids():
    spec, _ = _room()
    cal = _cal()
    model = SonarModel(inverse="calibrated", calibration=cal, m_max=1 - 1e-9)
    scan = SonarScan(ranges=[2.0], poses=[[3.0, 2.0, 0.3]], aperture=APERTURE, min_range=0.1,
                     max_range=5.0)
    bayes = BayesGrid(spec, p_min=1e-6, p_max=1 - 1e-3, footprint_error=1e-4)
    ds = DSGrid(spec, p_min=0.0, p_max=1.0)  # no clamp: BetP is P_s itself
    bayes.update_scan(scan, model)
    ds.update_scan(scan, model)
    index, phi_o, phi_e = scan_evidence(scan, model, spec)
    ps = 0.5 + 0.5 * (phi_o.astype(float) - phi_e.astype(float))
    got = bayes.prob().ravel()[index]
    np.testing.assert_allclose(got, np.clip(ps, 1e-6, 1 - 1e-3), atol=2e-6)
    # Matched masses: BetP of one update is the same probability.
    np.testing.assert_allclose(ds.pignistic().ravel()[index], ps, atol=2e-6)


def test_table_model_refuses_another_sonar_and_mixed_settings():
    spec, _ = _room()
    cal = _cal()
    model = SonarModel(inverse="calibrated", calibration=cal)
    scan = SonarScan(ranges=[2.0], poses=[[3.0, 2.0, 0.0]], aperture=0.5, min_range=0.1,
                     max_range=5.0)
    with pytest.raises(ValueError, match=r"aperture is 0\.5 but the calibration"):
        scan_evidence(scan, model, spec)
    with pytest.raises(ValueError, match="inverse='calibrated'"):
        SonarModel(calibration=cal)
    with pytest.raises(ValueError, match="inverse must be one of"):
        SonarModel(inverse="learned")
    back = SonarModel(**model.to_dict())
    assert back.inverse == "calibrated"
    np.testing.assert_array_equal(back.table().counts, cal.counts)
