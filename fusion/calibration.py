"""Measured sonar inverse models: P(occupied | reading bin), fitted on surveys with known truth.

The paper's inverse model (eqs. (1)–(3)) states how much a reading says about
each cell of its cone; nothing makes those numbers frequencies. A calibrated
model measures them instead (the "learning inverse measurement models" route
of occupancy-grid mapping): drive surveys where the occupancy of every cell is
known, and for each reading and each cell of its cone record the bin the pair
falls in and whether the cell is occupied. The frequency per bin is
P(occupied | bin).

Bins (:class:`SonarBins`) are

* the reading's range ``r`` (one extra bin for a reading with no echo,
  binned as if ``r = R_max``),
* the cell centre's bearing within the cone, ``q = |φ| / (Ψ/2)`` in [0, 1],
* the cell centre's range relative to the echo, ``u = δ − r`` (metres);
  cells with ``u`` past the last edge are behind the echo's surface and
  not modelled (no update).

From a frequency to evidence: Bayes' rule for a cell with prior ``p₀`` (the
occupied share of all sampled cells) gives the per-reading log-odds
increment ``logit P − logit p₀``. Written as the matched pair the grids take
(docs/model.md, "From evidence to each grid"),
``P' = σ(logit P − logit p₀)``, ``Φ_o = max(0, 2P' − 1)``,
``Φ_e = max(0, 1 − 2P')``: a Bayes grid then adds exactly
``logit P − logit p₀`` and a Dempster-Shafer grid gets masses whose
pignistic probability is ``P'``. Sparse bins are shrunk towards ``p₀``
(a Beta prior of ``strength`` pseudo-samples), so a bin seen a few times says
next to nothing rather than something extreme.

Everything here is pure numpy and numba: a real robot's logs with a surveyed
map calibrate the same way.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .atomic import atomic_write
from .sonar import bin_scan
from .types import GridSpec, SonarScan

__all__ = [
    "CALIBRATION_VERSION",
    "SonarBins",
    "SonarCalibration",
    "accumulate_sonar",
    "default_sonar_calibration",
    "fit_sonar_calibration",
]

#: Version of the calibration file format (:meth:`SonarCalibration.save`).
CALIBRATION_VERSION = 1

#: The table that ships with the package (written by ``sonarsift calibrate``).
DEFAULT_TABLE = Path(__file__).with_name("data") / "sonar_calibration.json"


def _edges(name: str, values, *, low: float | None = None, high: float | None = None
           ) -> np.ndarray:
    a = np.asarray(values, dtype=np.float64).reshape(-1)
    if a.size < 2 or not np.all(np.isfinite(a)) or not np.all(np.diff(a) > 0):
        raise ValueError(f"SonarBins.{name} must be >= 2 finite, strictly increasing edges, "
                         f"got {values!r}")
    if low is not None and a[0] < low:
        raise ValueError(f"SonarBins.{name} must start at >= {low}, got {a[0]}")
    if high is not None and a[-1] > high:
        raise ValueError(f"SonarBins.{name} must end at <= {high}, got {a[-1]}")
    return a


def _default_offsets() -> np.ndarray:
    # Fine (2.5 cm, half a cell at the presets' 5 cm) around the echo, where the
    # frequency changes fastest; coarse towards the transducer, where free
    # space varies slowly with range.
    far = [-5.0, -3.0, -2.0, -1.5, -1.0, -0.75, -0.5, -0.4, -0.3]
    near = np.round(np.arange(-0.25, 0.30001, 0.025), 6)
    return np.concatenate([far, near])


@dataclass(frozen=True, eq=False)
class SonarBins:
    """Bin edges of a sonar calibration.

    Parameters
    ----------
    range_edges : (R+1,) float
        Edges of the echo range ``r`` (metres); an echo outside them is not
        used (not sampled, no update). The no-echo readings get their own bin.
    bearing_edges : (B+1,) float
        Edges of ``q = |φ| / (Ψ/2)``, from 0 to 1.
    offset_edges : (U+1,) float
        Edges of ``u = δ − r`` (metres). Cells with ``u`` beyond the last
        edge lie behind the echo and get no update; cells before the first
        edge are treated as in the first bin.
    """

    range_edges: np.ndarray = field(default_factory=lambda: np.round(np.arange(0.1, 5.0001,
                                                                               0.25), 6))
    bearing_edges: np.ndarray = field(default_factory=lambda: np.linspace(0.0, 1.0, 6))
    offset_edges: np.ndarray = field(default_factory=_default_offsets)

    def __post_init__(self) -> None:
        object.__setattr__(self, "range_edges", _edges("range_edges", self.range_edges, low=0.0))
        b = _edges("bearing_edges", self.bearing_edges, low=0.0, high=1.0)
        if b[0] != 0.0 or b[-1] != 1.0:
            raise ValueError(f"SonarBins.bearing_edges must run from 0 to 1, got {b[0]}..{b[-1]}")
        object.__setattr__(self, "bearing_edges", b)
        object.__setattr__(self, "offset_edges", _edges("offset_edges", self.offset_edges))

    @property
    def shape(self) -> tuple[int, int, int]:
        """``(R + 1, B, U)``: range bins plus the no-echo bin, bearing bins, offset bins."""
        return (self.range_edges.size, self.bearing_edges.size - 1, self.offset_edges.size - 1)

    def to_dict(self) -> dict:
        """Return the edges as JSON-able lists."""
        return {k: getattr(self, k).tolist()
                for k in ("range_edges", "bearing_edges", "offset_edges")}


# --------------------------------------------------------------------------- API


def accumulate_sonar(scans: Iterable[SonarScan], truth, spec: GridSpec, bins: SonarBins,
                     counts: np.ndarray | None = None,
                     occupied: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Count, per bin, the cells the scans' cones cover and how many of them are occupied.

    Parameters
    ----------
    scans : iterable of SonarScan
        Readings with the poses they were taken at (one aperture, μ and
        R_max for all of them).
    truth : (rows, cols) bool
        Ground-truth occupancy on ``spec``.
    spec : GridSpec
    bins : SonarBins
    counts, occupied : arrays of ``bins.shape``, optional
        Running totals to add to (updated in place); new zero arrays by default.

    Returns
    -------
    counts, occupied : float64 arrays of ``bins.shape``
    """
    truth = np.ascontiguousarray(np.asarray(truth, dtype=bool))
    if truth.shape != tuple(spec.shape):
        raise ValueError(f"truth has shape {truth.shape}, the grid is {tuple(spec.shape)}")
    if counts is None:
        counts = np.zeros(bins.shape)
    if occupied is None:
        occupied = np.zeros(bins.shape)
    for arr, name in ((counts, "counts"), (occupied, "occupied")):
        if arr.shape != bins.shape or arr.dtype != np.float64:
            raise ValueError(f"{name} must be float64 of shape {bins.shape}, "
                             f"got {arr.dtype} {arr.shape}")
    for scan in scans:
        if not isinstance(scan, SonarScan):
            raise ValueError(f"expected a SonarScan, got {type(scan).__name__}")
        bin_scan(scan, truth, spec, bins, counts, occupied)
    return counts, occupied


def matched_evidence(p: np.ndarray, p0: float, alpha: float, m_max: float
                     ) -> tuple[np.ndarray, np.ndarray]:
    """``(Φ_o, Φ_e)`` of frequencies ``p`` against the base rate ``p0`` (module docstring).

    ``P' = σ(logit p − logit p₀)``, ``Φ_o = α·max(0, 2P' − 1)``,
    ``Φ_e = α·max(0, 1 − 2P')``, each clipped to ``[0, m_max]``: the pair
    every measured inverse model (sonar, SIFT) hands to both grids.
    """
    if not 0.0 < m_max < 1.0:
        raise ValueError(f"m_max must be in (0, 1), got {m_max!r}")
    p0 = min(max(p0, 1e-9), 1.0 - 1e-9)
    p = np.clip(p, 1e-9, 1.0 - 1e-9)
    lo = np.log(p / (1.0 - p)) - math.log(p0 / (1.0 - p0))
    pp = 1.0 / (1.0 + np.exp(-lo))
    return (np.clip(alpha * (2.0 * pp - 1.0), 0.0, m_max),
            np.clip(alpha * (1.0 - 2.0 * pp), 0.0, m_max))


def write_table(path: str | os.PathLike, table: dict) -> Path:
    """Write a calibration table's dict as compact JSON, atomically; return the path."""
    path = Path(path)
    atomic_write(path, json.dumps(table, separators=(",", ":")).encode())
    return path


def read_table(path: str | os.PathLike, what: str) -> Any:
    """Read the JSON of a calibration table; ``ValueError`` naming ``what`` and the file."""
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"{what} file {os.fspath(path)!r} does not exist") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise ValueError(f"cannot read {what} {os.fspath(path)!r}: {exc}") from None


def check_count_tables(obj: Any, tables) -> None:
    """Check and normalise the count arrays of a calibration table ``obj`` (frozen dataclass).

    ``tables`` lists ``(counts_name, occupied_name, shape)``: each array becomes
    float64 of that shape, finite and >= 0, with ``occupied <= counts``; all the
    tables together must hold a sample.
    """
    owner = type(obj).__name__
    total = 0.0
    for counts_name, occupied_name, shape in tables:
        for name in (counts_name, occupied_name):
            try:
                a = np.asarray(getattr(obj, name), dtype=np.float64)
            except (TypeError, ValueError):
                raise ValueError(f"{owner}.{name} is not an array of numbers") from None
            if a.shape != tuple(shape):
                raise ValueError(f"{owner}.{name} has shape {a.shape}, the bins give "
                                 f"{tuple(shape)}")
            if not np.all(np.isfinite(a)) or np.any(a < 0):
                raise ValueError(f"{owner}.{name} must be finite and >= 0")
            object.__setattr__(obj, name, a)
        if np.any(getattr(obj, occupied_name) > getattr(obj, counts_name)):
            raise ValueError(f"{owner}.{occupied_name} exceeds {counts_name} in some bin")
        total += float(getattr(obj, counts_name).sum())
    if not total > 0:
        raise ValueError(f"{owner} has no samples")


def check_table_numbers(obj: Any, names) -> None:
    """Check the scalar fields of a calibration table: finite numbers, made float.

    ``resolution > 0``, ``strength >= 0`` and ``0 < discount <= 1`` are checked
    too, being fields of every table.
    """
    owner = type(obj).__name__
    for name in names:
        v = getattr(obj, name)
        if (isinstance(v, bool) or not isinstance(v, int | float | np.floating | np.integer)
                or not math.isfinite(v)):
            raise ValueError(f"{owner}.{name} must be a finite number, got {v!r}")
        object.__setattr__(obj, name, float(v))
    if not obj.resolution > 0:
        raise ValueError(f"{owner}.resolution must be > 0, got {obj.resolution}")
    if not obj.strength >= 0:
        raise ValueError(f"{owner}.strength must be >= 0, got {obj.strength}")
    if not 0.0 < obj.discount <= 1.0:
        raise ValueError(f"{owner}.discount must be in (0, 1], got {obj.discount}")
    if not isinstance(obj.provenance, dict):
        raise ValueError(f"{owner}.provenance must be a dict, got "
                         f"{type(obj.provenance).__name__}")


def model_table(value: Any, cls: type, owner: str, inverse: str):
    """Check the ``calibration`` argument of an inverse model (``SonarModel``, ``SiftModel``).

    A dict is read with ``cls.from_dict``; anything but ``cls`` is refused, and
    so is a table given to a model whose ``inverse`` is not "calibrated".
    """
    if isinstance(value, dict):
        value = cls.from_dict(value, f"{owner}.calibration")
    if not isinstance(value, cls):
        raise ValueError(f"{owner}.calibration must be a {cls.__name__}, got "
                         f"{type(value).__name__}")
    if inverse != "calibrated":
        raise ValueError(f"{owner}.calibration is given but inverse is {inverse!r}; "
                         "use inverse='calibrated'")
    return value


@dataclass(frozen=True, eq=False)
class SonarCalibration:
    """A measured sonar inverse model: sample counts per bin and the occupied share.

    Parameters
    ----------
    bins : SonarBins
    counts, occupied : float arrays of ``bins.shape``
        Samples per bin and how many of them were occupied cells.
    aperture, min_range, max_range : float
        The sonar it was measured with (radians, metres).
    resolution : float
        Grid cell size of the ground truth it was measured on (metres).
    strength : float, default 20
        Pseudo-samples of the Beta prior that shrinks each bin's frequency
        towards the overall occupied share ``prior``.
    discount : float, default 1
        Reliability α in (0, 1] of one reading: the evidence of each reading
        is scaled by α (Shafer's discounting of its masses; for the Bayes grid
        the same, matched, evidence). The frequencies are right for one
        reading, but a sonar ring reads the same cells hundreds of times from
        nearly the same place, and those readings are far from independent:
        summed as if they were, a wall's blur saturates into a thick wall.
        ``sonarsift calibrate`` fits α on its own surveys (the value that
        minimises the maps' Brier score over the visible cells).
    provenance : dict
        JSON-able description of where the samples came from.
    """

    bins: SonarBins
    counts: np.ndarray
    occupied: np.ndarray
    aperture: float
    min_range: float
    max_range: float
    resolution: float
    strength: float = 20.0
    discount: float = 1.0
    provenance: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.bins, SonarBins):
            raise ValueError(f"bins must be SonarBins, got {type(self.bins).__name__}")
        check_count_tables(self, [("counts", "occupied", self.bins.shape)])
        check_table_numbers(self, ("aperture", "min_range", "max_range", "resolution",
                                   "strength", "discount"))
        if not 0.0 < self.aperture < math.pi:
            raise ValueError(f"SonarCalibration.aperture must be in (0, pi), got {self.aperture}")
        if not 0.0 <= self.min_range < self.max_range:
            raise ValueError("SonarCalibration needs 0 <= min_range < max_range")

    @property
    def prior(self) -> float:
        """The occupied share of all samples, ``p₀``."""
        return float(self.occupied.sum() / self.counts.sum())

    def p_occupied(self) -> np.ndarray:
        """P(occupied | bin), shrunk towards :attr:`prior` by ``strength`` pseudo-samples."""
        p0 = self.prior
        return (self.occupied + self.strength * p0) / (self.counts + self.strength)

    def evidence(self, m_max: float = 0.98) -> tuple[np.ndarray, np.ndarray]:
        """Return the per-bin evidence pair ``(Φ_o, Φ_e)`` the grids take (module docstring).

        ``P' = σ(logit P − logit p₀)``, ``Φ_o = α·max(0, 2P' − 1)``,
        ``Φ_e = α·max(0, 1 − 2P')`` with α = :attr:`discount`, each clipped
        to ``[0, m_max]``.
        """
        return matched_evidence(self.p_occupied(), self.prior, self.discount, m_max)

    # ------------------------------------------------------------------ files

    def to_dict(self) -> dict[str, Any]:
        """Return the table as a JSON-able dict (the file format of :meth:`save`)."""
        return {
            "format": "sonarsift-sonar-calibration",
            "version": CALIBRATION_VERSION,
            "sonar": {"aperture": self.aperture, "min_range": self.min_range,
                      "max_range": self.max_range},
            "resolution": self.resolution,
            "strength": self.strength,
            "discount": self.discount,
            "bins": self.bins.to_dict(),
            "counts": self.counts.astype(np.int64).tolist(),
            "occupied": self.occupied.astype(np.int64).tolist(),
            "provenance": self.provenance,
        }

    def save(self, path: str | os.PathLike) -> Path:
        """Write the table as JSON (atomically); return the path."""
        return write_table(path, self.to_dict())

    @classmethod
    def from_dict(cls, d: Any, where: str = "calibration") -> SonarCalibration:
        """Build a table from :meth:`to_dict`'s output; ``where`` names it in errors."""
        if not isinstance(d, dict) or d.get("format") != "sonarsift-sonar-calibration":
            raise ValueError(f"{where}: not a sonarsift sonar calibration")
        if d.get("version") != CALIBRATION_VERSION:
            raise ValueError(f"{where}: calibration version {d.get('version')!r} is not "
                             f"supported (this sonarsift reads version {CALIBRATION_VERSION})")
        try:
            bins = SonarBins(**d["bins"])
            sonar = d["sonar"]
            return cls(bins=bins, counts=np.asarray(d["counts"], dtype=np.float64),
                       occupied=np.asarray(d["occupied"], dtype=np.float64),
                       aperture=sonar["aperture"], min_range=sonar["min_range"],
                       max_range=sonar["max_range"], resolution=d["resolution"],
                       strength=d.get("strength", 20.0), discount=d.get("discount", 1.0),
                       provenance=d.get("provenance", {}))
        except (KeyError, TypeError) as exc:
            raise ValueError(f"{where}: malformed calibration ({exc!r})") from None

    @classmethod
    def load(cls, path: str | os.PathLike) -> SonarCalibration:
        """Read a table written by :meth:`save`."""
        return cls.from_dict(read_table(path, "calibration"), os.fspath(path))


def fit_sonar_calibration(surveys: Iterable[tuple[Iterable[SonarScan], np.ndarray, GridSpec]],
                          bins: SonarBins | None = None, *, strength: float = 20.0,
                          provenance: dict | None = None) -> SonarCalibration:
    """Fit a :class:`SonarCalibration` from ``(scans, truth, spec)`` triples.

    All scans must come from one sonar (aperture, μ, R_max) and all truths
    share one resolution.
    """
    bins = SonarBins() if bins is None else bins
    counts = np.zeros(bins.shape)
    occupied = np.zeros(bins.shape)
    sonar = None
    res = None
    for scans, truth, spec in surveys:
        scans = list(scans)
        for scan in scans:
            key = (scan.aperture, scan.min_range, scan.max_range)
            if sonar is None:
                sonar = key
            elif not np.allclose(key, sonar):
                raise ValueError(f"scans of different sonars in one calibration: {sonar} "
                                 f"and {key}")
        if res is None:
            res = spec.resolution
        elif not math.isclose(res, spec.resolution):
            raise ValueError(f"truths of different resolutions: {res} and {spec.resolution}")
        accumulate_sonar(scans, truth, spec, bins, counts, occupied)
    if sonar is None:
        raise ValueError("no scans to calibrate from")
    return SonarCalibration(bins=bins, counts=counts, occupied=occupied, aperture=sonar[0],
                            min_range=sonar[1], max_range=sonar[2], resolution=res,
                            strength=strength, provenance=dict(provenance or {}))


_DEFAULT: SonarCalibration | None = None


def default_sonar_calibration() -> SonarCalibration:
    """Return the table shipped with the package (``sonarsift calibrate`` wrote it)."""
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = SonarCalibration.load(DEFAULT_TABLE)
    return _DEFAULT
