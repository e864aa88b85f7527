"""Measured SIFT landmark inverse model: P(occupied | bin), fitted on surveys with known truth.

The counterpart of the measured sonar model (:mod:`fusion.calibration`). The
paper-style landmark evidence of :func:`fusion.stereo.landmark_evidence`
(a Gaussian footprint of peak ``w_occupied`` and a free ray of weight
``w_free``) states how much a landmark says; a calibrated model measures it
instead: for every stereo frame of a survey whose ground truth is known,
each cell the frame's landmarks touch is put in a bin and counted, occupied
or not. The occupied share per bin is P(occupied | bin).

Each frame gives each cell at most one sample, the same cell set the paper
model updates (hits win over free, one hit per cell per frame), because the
landmarks of one frame are not independent measurements:

* a **hit** cell lies in the footprint of at least one landmark, a
  Mahalanobis distance ``m <= m_edges[-1]`` from it (the distance of the
  cell's point nearest to the landmark, under the (x, y) block of the
  landmark's covariance, as the paper model's footprint). Its bin is the
  range ``ρ`` of the landmark nearest to it in ``m`` (ties: the nearer
  landmark), that ``m``, and the **support**: how many of the frame's
  landmarks have the cell in their footprint;
* a **ray** cell lies on the 2-D line of sight from the camera centre to a
  landmark (the exact grid walk of :func:`fusion.raycast.ray_cells`, up to
  the landmark) and in no footprint of the frame. Its bin is the range
  ``ρ`` of that landmark and the distance ``u`` of the cell centre before
  it along the ray, ``u = ρ − t`` with ``t`` the centre's projection on the
  ray (metres); of several rays through a cell, the one with the largest
  ``u`` (ties: the nearer landmark).

The range ``ρ`` is the horizontal distance from the camera centre to the
landmark. It stands in for the depth ``Z`` along the optical axis, which
:class:`~fusion.types.Landmarks` does not carry (it holds no camera
orientation); within the camera's half field of view the two differ by the
factor ``cos`` of the landmark's bearing. ``Landmarks`` carries no
match-quality score either (ratio-test distance, patch correlation), so there
is no quality bin; the support count is the measure of agreement between
landmarks that the frame itself offers. A landmark whose range is outside
the range edges is not used (no sample, no evidence).

From a frequency to evidence, exactly as for the sonar: with ``p₀`` the
occupied share of all samples (hits and rays together: one population of
(frame, cell) pairs), ``P' = σ(logit P − logit p₀)``,
``Φ_o = α·max(0, 2P' − 1)``, ``Φ_e = α·max(0, 1 − 2P')``. For α = 1 a
Bayes grid adds exactly ``logit P − logit p₀`` per frame and a
Dempster-Shafer grid gets masses whose pignistic probability is ``P'``;
for α < 1 both take ``½ + α(P' − ½)`` (Shafer's discounting of the masses,
and its Bayes match). Sparse bins are shrunk towards ``p₀`` by a Beta prior
of ``strength`` pseudo-samples; α (``discount``) is the reliability of one
frame, fitted by ``sonarsift calibrate`` on the maps' Brier score.

Pure numpy (the footprint geometry is :mod:`fusion.stereo`'s, imported when
needed): a real robot's logs with a surveyed map calibrate the same way.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from .calibration import (
    check_count_tables,
    check_table_numbers,
    matched_evidence,
    model_table,
    read_table,
    write_table,
)
from .types import CellEvidence, GridSpec, Landmarks

__all__ = [
    "INVERSE_MODELS",
    "SIFT_CALIBRATION_VERSION",
    "LandmarkBins",
    "SiftBins",
    "SiftCalibration",
    "SiftModel",
    "accumulate_sift",
    "calibrated_landmark_evidence",
    "default_sift_calibration",
    "evidence_from_bins",
    "fit_sift_calibration",
    "landmark_bins",
]

#: Version of the SIFT calibration file format (:meth:`SiftCalibration.save`).
SIFT_CALIBRATION_VERSION = 1

#: The inverse models a :class:`SiftModel` can use.
INVERSE_MODELS = ("paper", "calibrated")

#: The table that ships with the package (written by ``sonarsift calibrate``).
DEFAULT_TABLE = Path(__file__).with_name("data") / "sift_calibration.json"

_FORMAT = "sonarsift-sift-calibration"


def _edges(name: str, values, *, low: float | None = None) -> np.ndarray:
    a = np.asarray(values, dtype=np.float64).reshape(-1)
    if a.size < 2 or not np.all(np.isfinite(a)) or not np.all(np.diff(a) > 0):
        raise ValueError(f"SiftBins.{name} must be >= 2 finite, strictly increasing edges, "
                         f"got {values!r}")
    if low is not None and a[0] < low:
        raise ValueError(f"SiftBins.{name} must start at >= {low}, got {a[0]}")
    return a


def _default_offsets() -> np.ndarray:
    # Fine (half a cell at the presets' 5 cm) just before the landmark, where
    # its depth error puts the surface it lies on; coarse towards the camera,
    # where a clear line of sight varies slowly with distance.
    return np.array([0.0, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.6, 0.8, 1.0, 1.5, 2.0, 3.0, 6.0])


@dataclass(frozen=True, eq=False)
class SiftBins:
    """Bin edges of a SIFT landmark calibration.

    Parameters
    ----------
    range_edges : (R+1,) float
        Edges of the landmark's range ``ρ`` (metres, horizontal distance from
        the camera centre). A landmark outside them is not used. The default
        runs to 6 m, past the farthest landmark the default stereo settings
        keep (depth ``z_max`` = 5 m at the edge of the field of view).
    mahalanobis_edges : (M+1,) float
        Edges of a hit cell's Mahalanobis distance ``m`` from its landmark,
        from 0; the last edge is the footprint's truncation (cells farther
        from every landmark are no hit). ``m`` at the last edge is in the
        last bin.
    support_edges : (S,) int
        Lower bounds of the support bins, from 1, strictly increasing: bin
        ``i`` holds supports ``support_edges[i] <= n < support_edges[i+1]``,
        the last bin every support from its bound up.
    offset_edges : (U+1,) float
        Edges of a ray cell's distance ``u`` before the landmark (metres).
        ``u`` below the first edge (a cell centre just past the landmark) is
        in the first bin, above the last edge in the last one.
    """

    range_edges: np.ndarray = field(default_factory=lambda: np.round(np.arange(0.0, 6.0001,
                                                                               0.25), 6))
    mahalanobis_edges: np.ndarray = field(
        default_factory=lambda: np.array([0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0]))
    support_edges: np.ndarray = field(default_factory=lambda: np.array([1, 2, 3, 5]))
    offset_edges: np.ndarray = field(default_factory=_default_offsets)

    def __post_init__(self) -> None:
        object.__setattr__(self, "range_edges", _edges("range_edges", self.range_edges, low=0.0))
        m = _edges("mahalanobis_edges", self.mahalanobis_edges, low=0.0)
        if m[0] != 0.0:
            raise ValueError(f"SiftBins.mahalanobis_edges must start at 0, got {m[0]}")
        object.__setattr__(self, "mahalanobis_edges", m)
        s = np.asarray(self.support_edges, dtype=np.float64).reshape(-1)
        if (s.size < 1 or not np.all(np.isfinite(s)) or not np.all(s == np.round(s))
                or s[0] != 1 or not np.all(np.diff(s) > 0)):
            raise ValueError("SiftBins.support_edges must be whole numbers starting at 1, "
                             f"strictly increasing, got {self.support_edges!r}")
        object.__setattr__(self, "support_edges", s.astype(np.int64))
        object.__setattr__(self, "offset_edges", _edges("offset_edges", self.offset_edges))

    @property
    def hit_shape(self) -> tuple[int, int, int]:
        """``(R, M, S)``: range, Mahalanobis-distance and support bins of the hit table."""
        return (self.range_edges.size - 1, self.mahalanobis_edges.size - 1,
                self.support_edges.size)

    @property
    def ray_shape(self) -> tuple[int, int]:
        """``(R, U)``: range and offset bins of the ray table."""
        return (self.range_edges.size - 1, self.offset_edges.size - 1)

    def to_dict(self) -> dict:
        """Return the edges as JSON-able lists."""
        return {k: getattr(self, k).tolist()
                for k in ("range_edges", "mahalanobis_edges", "support_edges", "offset_edges")}


# --------------------------------------------------------------------------- binning


class LandmarkBins(NamedTuple):
    """The cells one frame's landmarks touch and the bin of each (:func:`landmark_bins`).

    ``hit_index`` and ``ray_index`` are flat cell indices, each ascending and
    unique, disjoint from each other; ``hit_bin`` / ``ray_bin`` are flat
    (C-order) indices into arrays of ``SiftBins.hit_shape`` / ``ray_shape``.
    """

    hit_index: np.ndarray
    hit_bin: np.ndarray
    ray_index: np.ndarray
    ray_bin: np.ndarray


def _bin(edges: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Index ``i`` with ``edges[i] <= x < edges[i+1]`` (-1 below, ``len-1`` at or above the top)."""
    return np.searchsorted(edges, x, side="right") - 1


def _first_per_cell(keys: tuple[np.ndarray, ...], cell: np.ndarray) -> tuple[np.ndarray,
                                                                              np.ndarray]:
    """Order by ``cell`` then ``keys`` (lexsort, last key = least significant first).

    Returns the sorting permutation and the positions in it where each cell
    starts (the first entry of a cell is the one the keys rank first).
    """
    order = np.lexsort((*keys, cell))
    c = cell[order]
    first = np.flatnonzero(np.concatenate(([True], c[1:] != c[:-1]))) if c.size else \
        np.zeros(0, np.int64)
    return order, first


def landmark_bins(lm: Landmarks, spec: GridSpec, bins: SiftBins) -> LandmarkBins:
    """Bin the cells one frame's landmarks touch (module docstring: hits, then rays).

    The binning of the measured model (``SiftModel(inverse="calibrated")``),
    shared by fitting (:func:`accumulate_sift`) and mapping
    (:func:`calibrated_landmark_evidence`), so the binning that was measured
    is the binning that is applied. Cells off the grid are dropped.

    Raises
    ------
    ValueError
        If ``lm`` is not :class:`~fusion.types.Landmarks`, ``spec`` not a
        GridSpec, or a covariance has a negative variance.
    """
    from .raycast import ray_cells
    from .stereo import footprint_pairs

    if not isinstance(lm, Landmarks):
        raise ValueError(f"expected Landmarks, got {type(lm).__name__}")
    if not isinstance(spec, GridSpec):
        raise ValueError(f"landmark_bins needs a GridSpec, got {type(spec).__name__}")
    none = np.zeros(0, np.int64)
    if len(lm) == 0:
        return LandmarkBins(none, none, none.copy(), none.copy())
    cov = lm.cov[:, :2, :2]
    if np.any(cov[:, 0, 0] < 0) or np.any(cov[:, 1, 1] < 0):
        raise ValueError("Landmarks.cov has negative variances (not a covariance)")
    cam = lm.camera[:2]
    v = lm.points[:, :2] - cam[None, :]
    rho = np.hypot(v[:, 0], v[:, 1])
    n_r = bins.range_edges.size - 1
    rb = _bin(bins.range_edges, rho)
    use = (rb >= 0) & (rb < n_r)
    if not np.any(use):
        return LandmarkBins(none, none, none.copy(), none.copy())
    p, cov, rho, rb, v = lm.points[use], cov[use], rho[use], rb[use], v[use]
    lid = np.arange(p.shape[0])

    # Hits: the landmark nearest in m (ties: the nearer one, then the first).
    cell, li, m2 = footprint_pairs(p, cov, spec, float(bins.mahalanobis_edges[-1]))
    order, first = _first_per_cell((lid[li], rho[li], m2), cell)
    hit_index = cell[order][first]
    support = np.diff(np.append(first, cell.size))
    best = li[order][first]
    n_m = bins.mahalanobis_edges.size - 1
    mb = np.clip(_bin(bins.mahalanobis_edges, np.sqrt(m2[order][first])), 0, n_m - 1)
    sb = np.clip(_bin(bins.support_edges, support), 0, bins.support_edges.size - 1)
    hit_bin = np.ravel_multi_index((rb[best], mb, sb), bins.hit_shape) if hit_index.size else \
        none.copy()

    # Rays: camera centre -> landmark; a landmark at the camera frees nothing.
    ok = rho > 0
    if not np.any(ok):
        return LandmarkBins(hit_index, hit_bin.astype(np.int64), none, none.copy())
    ray = lid[ok]
    index, offsets = ray_cells(spec, cam, p[ok, :2])
    owner = np.repeat(ray, np.diff(offsets))
    cols = spec.shape[1]
    res = spec.resolution
    r_i, c_i = np.divmod(index, cols)
    xc = spec.origin[0] + (c_i + 0.5) * res - cam[0]
    yc = spec.origin[1] + (r_i + 0.5) * res - cam[1]
    u_hat = v[owner] / rho[owner, None]
    u = rho[owner] - (xc * u_hat[:, 0] + yc * u_hat[:, 1])
    # Of several rays through a cell, the largest u (the clearest line of sight).
    order, first = _first_per_cell((owner, rho[owner], -u), index)
    ray_index = index[order][first]
    best = owner[order][first]
    n_u = bins.offset_edges.size - 1
    ub = np.clip(_bin(bins.offset_edges, u[order][first]), 0, n_u - 1)
    ray_bin = np.ravel_multi_index((rb[best], ub), bins.ray_shape) if ray_index.size else \
        none.copy()
    # Hits win over free within one frame.
    keep = ~np.isin(ray_index, hit_index, assume_unique=True)
    return LandmarkBins(hit_index.astype(np.int64), np.asarray(hit_bin, np.int64),
                        ray_index[keep].astype(np.int64), np.asarray(ray_bin, np.int64)[keep])


def accumulate_sift(frames: Iterable[Landmarks], truth, spec: GridSpec, bins: SiftBins,
                    totals: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None,
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Count, per bin, the cells the frames' landmarks touch and how many of them are occupied.

    Parameters
    ----------
    frames : iterable of Landmarks
        One entry per stereo frame (world frame).
    truth : (rows, cols) bool
        Ground-truth occupancy on ``spec``.
    spec : GridSpec
    bins : SiftBins
    totals : (hit_counts, hit_occupied, ray_counts, ray_occupied), optional
        Running float64 totals of ``bins.hit_shape`` (the first two) and
        ``bins.ray_shape`` to add to (updated in place); zeros by default.

    Returns
    -------
    hit_counts, hit_occupied, ray_counts, ray_occupied : float64 arrays
    """
    truth = np.asarray(truth, dtype=bool)
    if truth.shape != tuple(spec.shape):
        raise ValueError(f"truth has shape {truth.shape}, the grid is {tuple(spec.shape)}")
    shapes = (bins.hit_shape, bins.hit_shape, bins.ray_shape, bins.ray_shape)
    if totals is None:
        totals = tuple(np.zeros(s) for s in shapes)
    totals = tuple(totals)
    names = ("hit_counts", "hit_occupied", "ray_counts", "ray_occupied")
    if len(totals) != 4:
        raise ValueError(f"totals must be four arrays ({', '.join(names)}), got {len(totals)}")
    for arr, shape, name in zip(totals, shapes, names, strict=True):
        if not isinstance(arr, np.ndarray) or arr.shape != shape or arr.dtype != np.float64:
            raise ValueError(f"{name} must be float64 of shape {shape}, got "
                             f"{getattr(arr, 'dtype', type(arr).__name__)} "
                             f"{getattr(arr, 'shape', '')}")
    flat_truth = truth.ravel()
    n_hit, n_ray = math.prod(bins.hit_shape), math.prod(bins.ray_shape)
    for lm in frames:
        b = landmark_bins(lm, spec, bins)
        for (cells, where), counts, occupied, n in (
                ((b.hit_index, b.hit_bin), totals[0], totals[1], n_hit),
                ((b.ray_index, b.ray_bin), totals[2], totals[3], n_ray)):
            counts.reshape(-1)[:] += np.bincount(where, minlength=n)
            occupied.reshape(-1)[:] += np.bincount(where, weights=flat_truth[cells], minlength=n)
    return totals


# --------------------------------------------------------------------------- the table


@dataclass(frozen=True, eq=False)
class SiftCalibration:
    """A measured SIFT landmark inverse model: sample counts per bin and the occupied share.

    Parameters
    ----------
    bins : SiftBins
    hit_counts, hit_occupied : float arrays of ``bins.hit_shape``
        Hit samples per bin and how many of them were occupied cells.
    ray_counts, ray_occupied : float arrays of ``bins.ray_shape``
        The same for ray samples.
    resolution : float
        Grid cell size of the ground truth it was measured on (metres).
    strength : float, default 20
        Pseudo-samples of the Beta prior that shrinks each bin's frequency
        towards the overall occupied share ``prior``.
    discount : float, default 1
        Reliability α in (0, 1] of one frame: its evidence is scaled by α.
        The frequencies are right for one frame, but a camera sees the same
        surface from nearly the same place frame after frame, and those
        frames' errors (a mismatched texture, a depth bias) repeat: summed as
        if independent, they saturate. ``sonarsift calibrate`` fits α on its
        own surveys (the value that minimises the SIFT maps' Brier score over
        the camera-visible cells).
    provenance : dict
        JSON-able description of where the samples came from.

    Raises
    ------
    ValueError
        Arrays of the wrong shape, negative or non-finite, more occupied than
        counted samples, no samples at all, or a setting out of range; the
        message names the field.
    """

    bins: SiftBins
    hit_counts: np.ndarray
    hit_occupied: np.ndarray
    ray_counts: np.ndarray
    ray_occupied: np.ndarray
    resolution: float
    strength: float = 20.0
    discount: float = 1.0
    provenance: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.bins, SiftBins):
            raise ValueError(f"bins must be SiftBins, got {type(self.bins).__name__}")
        check_count_tables(self, [("hit_counts", "hit_occupied", self.bins.hit_shape),
                                  ("ray_counts", "ray_occupied", self.bins.ray_shape)])
        check_table_numbers(self, ("resolution", "strength", "discount"))

    @property
    def prior(self) -> float:
        """The occupied share of all samples (hits and rays), ``p₀``."""
        return float((self.hit_occupied.sum() + self.ray_occupied.sum())
                     / (self.hit_counts.sum() + self.ray_counts.sum()))

    def p_occupied(self) -> tuple[np.ndarray, np.ndarray]:
        """P(occupied | bin) of the hit and the ray table, shrunk towards :attr:`prior`."""
        p0, k = self.prior, self.strength
        return ((self.hit_occupied + k * p0) / (self.hit_counts + k),
                (self.ray_occupied + k * p0) / (self.ray_counts + k))

    def evidence(self, m_max: float = 0.98) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                     np.ndarray]:
        """Return ``(hit Φ_o, hit Φ_e, ray Φ_o, ray Φ_e)`` per bin (module docstring).

        ``P' = σ(logit P − logit p₀)``, ``Φ_o = α·max(0, 2P' − 1)``,
        ``Φ_e = α·max(0, 1 − 2P')`` with α = :attr:`discount`, each clipped
        to ``[0, m_max]``.
        """
        if not 0.0 < m_max < 1.0:
            raise ValueError(f"m_max must be in (0, 1), got {m_max!r}")
        hit, ray = self.p_occupied()
        return (*matched_evidence(hit, self.prior, self.discount, m_max),
                *matched_evidence(ray, self.prior, self.discount, m_max))

    # ------------------------------------------------------------------ files

    def to_dict(self) -> dict[str, Any]:
        """Return the table as a JSON-able dict (the file format of :meth:`save`)."""
        return {
            "format": _FORMAT,
            "version": SIFT_CALIBRATION_VERSION,
            "resolution": self.resolution,
            "strength": self.strength,
            "discount": self.discount,
            "bins": self.bins.to_dict(),
            **{k: getattr(self, k).astype(np.int64).tolist()
               for k in ("hit_counts", "hit_occupied", "ray_counts", "ray_occupied")},
            "provenance": self.provenance,
        }

    def save(self, path: str | os.PathLike) -> Path:
        """Write the table as JSON (atomically); return the path."""
        return write_table(path, self.to_dict())

    @classmethod
    def from_dict(cls, d: Any, where: str = "SIFT calibration") -> SiftCalibration:
        """Build a table from :meth:`to_dict`'s output; ``where`` names it in errors."""
        if not isinstance(d, dict) or d.get("format") != _FORMAT:
            raise ValueError(f"{where}: not a sonarsift SIFT calibration")
        if d.get("version") != SIFT_CALIBRATION_VERSION:
            raise ValueError(f"{where}: SIFT calibration version {d.get('version')!r} is not "
                             f"supported (this sonarsift reads version "
                             f"{SIFT_CALIBRATION_VERSION})")
        try:
            if not isinstance(d["bins"], dict):
                raise TypeError("'bins' is not an object")
            return cls(bins=SiftBins(**d["bins"]),
                       **{k: d[k] for k in ("hit_counts", "hit_occupied", "ray_counts",
                                            "ray_occupied", "resolution")},
                       strength=d.get("strength", 20.0), discount=d.get("discount", 1.0),
                       provenance=d.get("provenance", {}))
        except (KeyError, TypeError) as exc:
            raise ValueError(f"{where}: malformed SIFT calibration ({exc!r})") from None
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None

    @classmethod
    def load(cls, path: str | os.PathLike) -> SiftCalibration:
        """Read a table written by :meth:`save`."""
        return cls.from_dict(read_table(path, "SIFT calibration"), os.fspath(path))


def fit_sift_calibration(surveys: Iterable[tuple[Iterable[Landmarks], np.ndarray, GridSpec]],
                         bins: SiftBins | None = None, *, strength: float = 20.0,
                         provenance: dict | None = None) -> SiftCalibration:
    """Fit a :class:`SiftCalibration` from ``(frames, truth, spec)`` triples of one resolution."""
    bins = SiftBins() if bins is None else bins
    totals = (np.zeros(bins.hit_shape), np.zeros(bins.hit_shape), np.zeros(bins.ray_shape),
              np.zeros(bins.ray_shape))
    res = None
    for frames, truth, spec in surveys:
        if res is None:
            res = spec.resolution
        elif not math.isclose(res, spec.resolution):
            raise ValueError(f"truths of different resolutions: {res} and {spec.resolution}")
        accumulate_sift(frames, truth, spec, bins, totals)
    if res is None or not totals[0].sum() + totals[2].sum() > 0:
        raise ValueError("no landmarks to calibrate from")
    return SiftCalibration(bins, *totals, resolution=res, strength=strength,
                           provenance=dict(provenance or {}))


_DEFAULT: SiftCalibration | None = None


def default_sift_calibration() -> SiftCalibration:
    """Return the table shipped with the package (``sonarsift calibrate`` wrote it)."""
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = SiftCalibration.load(DEFAULT_TABLE)
    return _DEFAULT


# --------------------------------------------------------------------------- the model


@dataclass(frozen=True)
class SiftModel:
    """Which inverse model turns a frame's landmarks into grid evidence.

    Parameters
    ----------
    inverse : {"paper", "calibrated"}, default "paper"
        ``"paper"``: the assumed footprint and free-ray weights of
        :class:`~fusion.stereo.StereoConfig` (``w_occupied``, ``w_free``,
        ``footprint_sigmas``, ``free_stop_sigmas``). ``"calibrated"``: the
        measured table (module docstring), which ignores those four;
        ``StereoConfig.m_max`` still caps the evidence.
    calibration : SiftCalibration or dict, optional
        The table of ``inverse="calibrated"``; default the one shipped with
        the package (:func:`default_sift_calibration`).

    Raises
    ------
    ValueError
        An unknown ``inverse``, a ``calibration`` that is not a table (or a
        malformed dict of one), or a table given with ``inverse="paper"``.
    """

    inverse: str = "paper"
    calibration: Any = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        if self.inverse not in INVERSE_MODELS:
            raise ValueError(f"SiftModel.inverse must be one of {', '.join(INVERSE_MODELS)}, "
                             f"got {self.inverse!r}")
        if self.calibration is not None:
            object.__setattr__(self, "calibration", model_table(
                self.calibration, SiftCalibration, "SiftModel", self.inverse))

    def table(self) -> SiftCalibration | None:
        """Return the :class:`SiftCalibration` in use (None for "paper")."""
        if self.inverse != "calibrated":
            return None
        return self.calibration if self.calibration is not None else default_sift_calibration()

    def to_dict(self) -> dict:
        """JSON-able settings; a custom table is included whole, the shipped one by name."""
        out: dict[str, Any] = {"inverse": self.inverse}
        if self.calibration is not None:
            out["calibration"] = self.calibration.to_dict()
        return out

    def _tables(self, m_max: float):
        """``(bins, hit Φ_o, hit Φ_e, ray Φ_o, ray Φ_e)``, flat float32, cached per table, cap."""
        cal = self.table()
        cached = getattr(self, "_cache", None)
        if cached is None or cached[0] is not cal or cached[1] != m_max:
            arrays = tuple(np.ascontiguousarray(a, np.float32).reshape(-1)
                           for a in cal.evidence(m_max))
            cached = (cal, m_max, cal.bins, *arrays)
            object.__setattr__(self, "_cache", cached)
        return cached[2:]


def calibrated_landmark_evidence(lm: Landmarks, spec: GridSpec, model: SiftModel,
                                 m_max: float = 0.98) -> CellEvidence:
    """Grid evidence of one frame's landmarks under the measured model.

    Every cell of :func:`landmark_bins` gets its bin's ``(Φ_o, Φ_e)``
    (:meth:`SiftCalibration.evidence` with cap ``m_max``); cells whose bin
    carries no evidence (P = p₀ exactly) are left out. Called by
    :func:`fusion.stereo.landmark_evidence` for ``model.inverse ==
    "calibrated"``.

    Returns
    -------
    CellEvidence
        Unique flat indices in increasing order; one of Φ_o, Φ_e is 0.
    """
    if not isinstance(model, SiftModel) or model.inverse != "calibrated":
        raise ValueError("calibrated_landmark_evidence needs SiftModel(inverse='calibrated'), "
                         f"got {model!r}")
    bins, *tables = model._tables(float(m_max))
    return evidence_from_bins(landmark_bins(lm, spec, bins), *tables)


def evidence_from_bins(b: LandmarkBins, hit_o: np.ndarray, hit_e: np.ndarray,
                       ray_o: np.ndarray, ray_e: np.ndarray) -> CellEvidence:
    """Look a frame's binned cells up in flat evidence tables (float32, C order).

    What :func:`calibrated_landmark_evidence` does after binning; exposed so
    that replaying one frame under several tables (``sonarsift calibrate``
    fitting α) bins it once.
    """
    index = np.concatenate([b.hit_index, b.ray_index])
    phi_o = np.concatenate([hit_o[b.hit_bin], ray_o[b.ray_bin]])
    phi_e = np.concatenate([hit_e[b.hit_bin], ray_e[b.ray_bin]])
    keep = (phi_o != 0) | (phi_e != 0)
    order = np.argsort(index[keep], kind="stable")
    return CellEvidence(index[keep][order], phi_o[keep][order], phi_e[keep][order])
