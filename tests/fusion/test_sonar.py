"""Sonar inverse model (eqs. (1)-(3), corrected): geometry, check values, edge cases."""

import dataclasses
import math
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sonarsift.fusion import BayesGrid, DSGrid, GridSpec, SonarModel, SonarScan, sonar_evidence
from sonarsift.fusion.sonar import sonar_evidence_dense

RES = 0.05
SPEC = GridSpec(origin=(-4.0, -4.0), resolution=RES, shape=(160, 160))
MODEL = SonarModel()  # ε 0.1, m_max 0.98, r_ref 1, no echo skipped
#: The sonar's geometry (SonarScan's field names): Ψ 25°, μ 0.1 m, R_max 5 m.
SONAR = dict(aperture=math.radians(25.0), min_range=0.1, max_range=5.0)
# A pose on a cell centre facing +x: the cells of its row lie on the beam axis (φ = 0).
CENTRE = SPEC.cell_to_world(80, 80)
POSE = (float(CENTRE[0]), float(CENTRE[1]), 0.0)


def geometry(pose, spec=SPEC):
    xc, yc = spec.cell_centres()
    dx, dy = xc - pose[0], yc - pose[1]
    delta = np.hypot(dx, dy)
    phi = (np.arctan2(dy, dx) - pose[2] + np.pi) % (2 * np.pi) - np.pi
    return delta, phi


def test_axis_check_values():
    r = 2.0  # kappa = r_ref / r = 0.5
    ev = sonar_evidence(MODEL, POSE, r, False, SPEC, **SONAR)
    po, pe = ev.dense(SPEC)
    row = 80
    col_at = lambda d: 80 + round(d / RES)  # noqa: E731
    assert po[row, col_at(2.0)] == pytest.approx(0.5, abs=1e-6)  # O_s peak = kappa
    assert po[row, col_at(1.95)] == pytest.approx(0.5 * (1 - 0.25), abs=1e-6)
    # Free: F_s = 1 - ((d - mu)/(r - eps - mu))^2 at d = 1.0: 1 - (0.9/1.8)^2 = 0.75.
    assert pe[row, col_at(1.0)] == pytest.approx(0.75, abs=1e-6)
    assert pe[row, col_at(2.0)] == 0
    assert po[row, col_at(1.0)] == 0
    # Off-axis angular weight A_n = 1 - (2 phi / Psi)^2 (hand-computed at a known cell).
    delta, phi = geometry(POSE)
    rr, cc = 80 + 4, col_at(1.0)
    an = 1 - (phi[rr, cc] / (SONAR["aperture"] / 2)) ** 2
    f = 1 - ((delta[rr, cc] - 0.1) / 1.8) ** 2
    assert pe[rr, cc] == pytest.approx(an * f, abs=1e-6)


def test_kappa_caps_at_one_below_r_ref_and_m_max():
    ev = sonar_evidence(MODEL, POSE, 0.5, False, SPEC, **SONAR)
    assert ev.phi_o.max() == pytest.approx(0.98)  # kappa = 1, clipped at m_max


@pytest.mark.parametrize("r", [0.6, 1.3, 2.45, 4.0])
def test_untouched_regions_and_band(r):
    po, pe = sonar_evidence(MODEL, POSE, r, False, SPEC, **SONAR).dense(SPEC)
    delta, phi = geometry(POSE)
    touched = (po > 0) | (pe > 0)
    half = SONAR["aperture"] / 2
    assert not touched[np.abs(phi) > half + 1e-9].any()  # outside the aperture
    assert not touched[delta > r + MODEL.epsilon + 1e-9].any()  # behind the echo band
    assert not touched[delta < SONAR["min_range"] - 1e-9].any()  # blind zone
    assert np.all(np.abs(delta[po > 0] - r) <= MODEL.epsilon + 1e-9)  # band at r within eps
    assert np.all(delta[pe > 0] <= r - MODEL.epsilon + 1e-9)
    assert po.max() > 0
    assert pe.max() > 0
    assert np.all((po >= 0) & (po <= 0.98) & (pe >= 0) & (pe <= 0.98) & (po + pe <= 1))
    assert not (po > 0)[pe > 0].any()  # disjoint supports


def test_invalid_and_degenerate_readings():
    # r < mu: invalid, skipped.
    ev = sonar_evidence(MODEL, POSE, 0.05, False, SPEC, **SONAR)
    assert ev.phi_o.size == 0
    # r - eps <= mu: occupied band only, no free region.
    ev = sonar_evidence(MODEL, POSE, 0.15, False, SPEC, **SONAR)
    assert ev.phi_o.max() > 0
    assert ev.phi_e.max() == 0
    # r - eps == mu exactly (F_s's denominator is 0): the same, and no NaN.
    assert 0.2 - MODEL.epsilon == SONAR["min_range"]
    ev = sonar_evidence(MODEL, POSE, 0.2, False, SPEC, **SONAR)
    assert np.all(np.isfinite(ev.phi_o))
    assert np.all(np.isfinite(ev.phi_e))
    assert ev.phi_o.max() > 0
    assert ev.phi_e.max() == 0
    g = BayesGrid(SPEC)
    g.update_scan(SonarScan([0.2], [POSE], no_echo=[False], **SONAR), MODEL)
    assert np.all(np.isfinite(g.log_odds))
    assert g.log_odds.min() == 0  # no free (negative) update anywhere
    assert g.log_odds.max() > 0
    # mu = 0: the transducer's own cell centre (delta = 0) is untouched.
    mu0 = dict(SONAR, min_range=0.0)
    po, pe = sonar_evidence(MODEL, POSE, 1.0, False, SPEC, **mu0).dense(SPEC)
    assert po[80, 80] == 0
    assert pe[80, 80] == 0
    assert pe[80, 81] > 0
    # r == 0 with mu == 0: finite, no NaN.
    po, pe = sonar_evidence(MODEL, POSE, 0.0, False, SPEC, **mu0).dense(SPEC)
    assert np.all(np.isfinite(po))
    assert np.all(np.isfinite(pe))


def test_no_echo_free_and_skip():
    free = dataclasses.replace(MODEL, no_echo="free")
    ev = sonar_evidence(free, POSE, float("nan"), True, SPEC, **SONAR)  # range unused on no echo
    po, pe = ev.dense(SPEC)
    delta, _ = geometry(POSE)
    assert po.max() == 0
    assert 0 < pe.max() <= free.no_echo_weight + 1e-7
    assert pe[delta > SONAR["max_range"] + 1e-9].max(initial=0) == 0
    # Reaches out towards R_max: something touched beyond 3.5 m (grid edge at ~4 m).
    assert (pe[delta > 3.5] > 0).any()
    # r >= R_max without the flag counts as no echo too.
    po2, pe2 = sonar_evidence(free, POSE, 5.0, False, SPEC, **SONAR).dense(SPEC)
    np.testing.assert_array_equal(pe2, pe)
    assert po2.max() == 0
    # "skip", the default, ignores the reading.
    assert SonarModel().no_echo == "skip"
    assert sonar_evidence(MODEL, POSE, 5.0, True, SPEC, **SONAR).phi_o.size == 0


def test_epsilon_clamped_to_one_cell():
    fine = SonarModel(epsilon=0.001)
    assert fine.epsilon_for(SPEC) == RES
    ev = sonar_evidence(fine, POSE, 1.234, False, SPEC, **SONAR)
    assert ev.phi_o.max() > 0  # the band still holds cell centres


@pytest.mark.parametrize("bad", [float("nan"), -0.5, float("inf")])
def test_bad_ranges_rejected(bad):
    with pytest.raises(ValueError, match="range"):
        sonar_evidence(MODEL, POSE, bad, False, SPEC, **SONAR)
    scan = SonarScan([1.0, bad], [POSE, POSE], no_echo=[False, False], **SONAR)
    g = BayesGrid(SPEC)
    d = DSGrid(SPEC)
    with pytest.raises(ValueError, match="sonar range 1"):
        g.update_scan(scan, MODEL)
    with pytest.raises(ValueError, match="sonar range 1"):
        d.update_scan(scan, MODEL)
    assert not g.observed.any()
    assert not d.observed.any()


@pytest.mark.parametrize("kw", [dict(epsilon=0.0), dict(m_max=1.0), dict(m_max=0.0),
                                dict(r_ref=0.0), dict(r_ref=float("inf")), dict(no_echo="clear"),
                                dict(no_echo_weight=0.0), dict(no_echo_weight=1.5),
                                dict(epsilon=float("nan")), dict(epsilon="0.1")])
def test_bad_model(kw):
    with pytest.raises(ValueError, match=f"SonarModel.{next(iter(kw))}"):
        SonarModel(**kw)


@pytest.mark.parametrize("name", ["aperture", "min_range", "max_range"])
def test_the_model_holds_no_sonar_geometry(name):
    """Aperture and ranges are the hardware's: the scan carries them, the model refuses them."""
    with pytest.raises(TypeError, match=name):
        SonarModel(**{name: SONAR[name]})


@pytest.mark.parametrize(("change", "needle"), [
    (dict(aperture=0.0), "aperture"), (dict(aperture=4.0), "aperture"),
    (dict(aperture=float("nan")), "aperture"), (dict(min_range=6.0), "min_range < max_range"),
    (dict(min_range=-0.1), "min_range < max_range"), (dict(max_range=float("inf")), "max_range"),
    (dict(max_range="5"), "max_range"),
])
@pytest.mark.parametrize("fn", [sonar_evidence, sonar_evidence_dense])
def test_bad_geometry(fn, change, needle):
    with pytest.raises(ValueError, match=needle):
        fn(MODEL, POSE, 1.0, False, SPEC, **dict(SONAR, **change))
    with pytest.raises(ValueError, match=needle):
        SonarScan([1.0], [POSE], **dict(SONAR, **change))


def test_geometry_is_required_for_a_single_reading():
    with pytest.raises(TypeError, match="aperture"):
        sonar_evidence(MODEL, POSE, 1.0, False, SPEC)


def test_a_scan_maps_with_its_own_geometry():
    """A narrow short-range sonar's scan touches only its own cone, whatever the model."""
    narrow = dict(aperture=0.3, min_range=0.4, max_range=2.0)
    scan = SonarScan([1.5, 9.0], [POSE, POSE], no_echo=[False, True], **narrow)
    delta, phi = geometry(POSE)
    for model in (None, MODEL, SonarModel(no_echo="free")):
        g = BayesGrid(SPEC)
        g.update_scan(scan, model)
        touched = g.observed
        assert touched.any()
        assert not touched[np.abs(phi) > 0.15 + 1e-9].any()
        assert not touched[delta < 0.4 - 1e-9].any()
        assert not touched[delta > 2.0 + 1e-9].any()
        # The cells the single-reading evidence with that geometry touches.
        want = np.zeros(SPEC.shape, bool)
        for r, ne in ((1.5, False), (9.0, True)):
            ev = sonar_evidence(MODEL if model is None else model, POSE, r, ne, SPEC, **narrow)
            want |= np.logical_or(*ev.dense(SPEC))
        np.testing.assert_array_equal(touched, want)
    # The 25° cone reaches cells the 0.3 rad one does not.
    wide = BayesGrid(SPEC)
    wide.update_scan(SonarScan([1.5], [POSE], **SONAR))
    assert (wide.observed & (np.abs(phi) > 0.15 + 1e-9)).any()


def test_bad_pose():
    with pytest.raises(ValueError, match="pose"):
        sonar_evidence(MODEL, (0.0, np.nan, 0.0), 1.0, False, SPEC, **SONAR)


def test_pose_off_grid_is_clipped_not_wrapped():
    # Evaluate on a big grid, then on a sub-grid that the sensor lies outside of:
    # the sub-grid must equal the crop (nothing wrapped to the far side).
    big = GridSpec(origin=(-4.0, -4.0), resolution=RES, shape=(160, 160))
    sub = GridSpec(origin=(-2.0, -3.0), resolution=RES, shape=(60, 100))  # rows 20:80, cols 40:140
    pose = (-2.6, -1.1, 0.2)  # left of `sub`, looking into it
    po_b, pe_b = sonar_evidence(MODEL, pose, 3.0, False, big, **SONAR).dense(big)
    ev = sonar_evidence(MODEL, pose, 3.0, False, sub, **SONAR)
    po_s, pe_s = ev.dense(sub)
    np.testing.assert_array_equal(po_s, po_b[20:80, 40:140])
    np.testing.assert_array_equal(pe_s, pe_b[20:80, 40:140])
    assert po_s.max() > 0
    # Facing away from the grid: nothing at all.
    ev = sonar_evidence(MODEL, (-2.6, -1.1, math.pi), 3.0, False, sub, **SONAR)
    assert ev.touched.sum() == 0
    # Far away: empty window, no overflow.
    assert sonar_evidence(MODEL, (1e12, -1e12, 1.0), 3.0, False, sub, **SONAR).phi_o.size == 0


def test_scan_off_grid_poses_are_clipped_not_wrapped():
    """The fused scan kernel on a sub-grid equals the crop of the same scan on a larger grid."""
    big = GridSpec(origin=(-4.0, -4.0), resolution=RES, shape=(160, 160))
    sub = GridSpec(origin=(-2.0, -3.0), resolution=RES, shape=(60, 100))  # rows 20:80, cols 40:140
    # Left of, below, right of `sub`, and far away; all facing into or past it.
    poses = [(-2.6, -1.1, 0.2), (0.5, -3.4, 1.4), (3.3, -2.0, 2.9), (1e9, 1e9, 0.0),
             (-2.6, -1.1, math.pi)]
    scan = SonarScan([3.0, 2.0, 1.8, 1.0, 2.0], poses,
                     no_echo=[False, False, True, False, False], **SONAR)
    grids = {}
    for name, spec in (("big", big), ("sub", sub)):
        b, d = BayesGrid(spec), DSGrid(spec)
        b.update_scan(scan, MODEL)
        d.update_scan(scan, MODEL)
        grids[name] = b, d
    (bb, db), (bs, ds) = grids["big"], grids["sub"]
    crop = (slice(20, 80), slice(40, 140))
    assert bs.observed.sum() > 100
    np.testing.assert_array_equal(bs.observed, bb.observed[crop])
    np.testing.assert_allclose(bs.log_odds, bb.log_odds[crop], atol=1e-5)
    np.testing.assert_allclose(ds.masses, db.masses[crop], atol=1e-5)
    np.testing.assert_allclose(ds.conflict, db.conflict[crop], atol=1e-5)


def test_read_only_install_and_lazy_compile(tmp_path):
    """A copy of fusion where numba can write no cache anywhere still works, warning once.

    Every cache location is made impossible to create (a regular file stands
    where numba wants a directory), which works even for root, where
    permission bits would not. The import itself must compile nothing.
    """
    from sonarsift import fusion

    pkg = tmp_path / "site"
    shutil.copytree(Path(fusion.__file__).parent, pkg / "fusion",
                    ignore=shutil.ignore_patterns("__pycache__"))
    (pkg / "fusion" / "__pycache__").write_text("not a directory")
    blocker = tmp_path / "blocker"
    blocker.write_text("")
    env = dict(os.environ, PYTHONPATH=str(pkg), PYTHONDONTWRITEBYTECODE="1",
               NUMBA_CACHE_DIR=str(blocker / "numba"), HOME=str(blocker / "home"),
               XDG_CACHE_HOME=str(blocker / "xdg"))
    code = textwrap.dedent(f"""
        import warnings
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            import fusion
            import fusion.combine, fusion.sonar
        assert fusion.__file__.startswith({str(pkg)!r}), fusion.__file__
        kernels = [v for m in (fusion.sonar, fusion.combine) for v in vars(m).values()
                   if hasattr(v, "signatures") and hasattr(v, "py_func")]
        assert len(kernels) >= 10, kernels
        assert not any(k.signatures for k in kernels), "compiled at import"
        assert not any(k._cache.cache_path for k in kernels), "a cache was found"
        msgs = [str(x.message) for x in w if "cannot cache" in str(x.message)]
        assert len(msgs) == 1, msgs  # once per process, not once per kernel
        assert "NUMBA_CACHE_DIR" in msgs[0]
        import numpy as np
        spec = fusion.GridSpec((-1.0, -1.0), 0.05, (40, 40))
        scan = fusion.SonarScan([1.0], [(0.0, 0.0, 0.0)], 0.4, 0.1, 5.0)
        b = fusion.BayesGrid(spec)
        b.update_scan(scan)
        assert b.prob().max() > 0.5 > b.prob().min()
        print("ok")
    """)
    out = subprocess.run([sys.executable, "-c", code], env=env, cwd=tmp_path,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.strip().endswith("ok")


@settings(max_examples=40, deadline=None)
@given(
    x=st.floats(-5.0, 5.0), y=st.floats(-5.0, 5.0), th=st.floats(-7.0, 7.0),
    r=st.floats(0.0, 6.0), no_echo=st.booleans(),
    aperture=st.sampled_from([0.2, math.radians(25), 1.2]),
    min_range=st.sampled_from([0.0, 0.1, 0.4]), no_echo_rule=st.sampled_from(["skip", "free"]),
)
def test_window_kernel_matches_dense_numpy(x, y, th, r, no_echo, aperture, min_range,
                                           no_echo_rule):
    model = SonarModel(no_echo=no_echo_rule)
    sonar = dict(aperture=aperture, min_range=min_range, max_range=3.0)
    ev = sonar_evidence(model, (x, y, th), r, no_echo, SPEC, **sonar)
    po, pe = ev.dense(SPEC)
    ro, re = sonar_evidence_dense(model, (x, y, th), r, no_echo, SPEC, **sonar)
    np.testing.assert_allclose(po, ro, atol=2e-6)
    np.testing.assert_allclose(pe, re, atol=2e-6)
    assert np.all(po + pe <= 1.0)
    assert np.all(po <= model.m_max)
    assert np.all(pe <= model.m_max)


def test_scan_path_equals_cell_path():
    """update_scan (fused numba pass) == update_cells with each beam's evidence, bit for bit."""
    rng = np.random.default_rng(3)
    poses = np.column_stack([rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6), rng.uniform(-3, 3, 6)])
    ranges = rng.uniform(0.05, 3.0, 6)
    no_echo = np.array([False, False, True, False, False, False])
    scan = SonarScan(ranges, poses, no_echo=no_echo, **SONAR)
    b1, d1 = BayesGrid(SPEC), DSGrid(SPEC)
    b1.update_scan(scan, MODEL)
    d1.update_scan(scan, MODEL)
    b2, d2 = BayesGrid(SPEC), DSGrid(SPEC)
    for i in range(6):
        ev = sonar_evidence(MODEL, poses[i], ranges[i], no_echo[i], SPEC, **SONAR)
        ev = ev.to_cells(SPEC)
        b2.update_cells(ev)
        d2.update_cells(ev)
    np.testing.assert_array_equal(b1.log_odds, b2.log_odds)
    np.testing.assert_array_equal(d1.masses, d2.masses)
    np.testing.assert_array_equal(d1.conflict, d2.conflict)
    np.testing.assert_array_equal(b1.observed, d2.observed)
    assert b1.observed.any()
