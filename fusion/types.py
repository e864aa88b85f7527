"""Plain data types shared by every part: the grid geometry and the measurements.

These are pure numpy containers. ``sim`` fills them from MuJoCo, a user fills
them from a real robot's logs; ``fusion`` and ``planner`` only read them.

Frames and units
----------------
World frame: x east, y north, z up, metres; headings θ in radians,
counter-clockwise from +x. Grid cell ``(row, col)`` covers
``x ∈ [ox + col·res, ox + (col+1)·res)`` and ``y ∈ [oy + row·res, oy + (row+1)·res)``:
row 0 is the *bottom* row (smallest y), so plot grids with ``origin="lower"``.
Camera poses are 4×4 world-from-camera transforms in the OpenCV optical
convention (x right, y down, z forward along the optical axis).
"""

from __future__ import annotations

import math
import numbers
import os
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "MAX_GRID_CELLS",
    "MAX_GRID_CELLS_ENV",
    "CellEvidence",
    "GridSpec",
    "Landmarks",
    "SonarScan",
    "StereoFrame",
    "check_sonar_geometry",
    "mapper_bytes_per_cell",
    "max_grid_cells",
]

MAX_GRID_CELLS: int = 100_000_000
"""Default limit on a :class:`GridSpec`'s cell count (rows × cols).

Chosen from the robot's world, not from one scene: it admits a 100 m × 100 m
building floor (a large office storey) at 1 cm cells, finer than anything the
sensors resolve (the sonar model's range error ε is 10 cm and widens to one
cell on finer grids; the presets map at 5 and 10 cm), and a generated
building (at most 30 m × 30 m) at 1 cm stays an order of magnitude under it.
What it stops is a mistyped resolution or a corrupt file asking for hundreds
of GiB. Raise it with the environment variable :data:`MAX_GRID_CELLS_ENV`
(read each time a grid is checked) or by assigning this attribute.
"""

MAX_GRID_CELLS_ENV = "SONARSIFT_MAX_GRID_CELLS"
"""Environment variable that overrides :data:`MAX_GRID_CELLS` (a positive integer)."""


def max_grid_cells() -> int:
    """Return the grid-size limit in force (cells).

    ``$SONARSIFT_MAX_GRID_CELLS`` if set, else :data:`MAX_GRID_CELLS`; read on
    every call, so a change to either takes effect for the next grid.

    Raises
    ------
    ValueError
        If the environment variable is set but is not a positive integer, or
        :data:`MAX_GRID_CELLS` was set to something else.
    """
    raw = os.environ.get(MAX_GRID_CELLS_ENV)
    if raw is None or not raw.strip():
        value = _whole(MAX_GRID_CELLS)
        if value is None or value <= 0:
            raise ValueError(
                f"sonarsift.fusion.types.MAX_GRID_CELLS must be a positive integer, got "
                f"{MAX_GRID_CELLS!r}"
            )
        return value
    text = raw.strip()
    try:
        value = int(text)
    except ValueError:
        try:  # "1e9" is a fair way to write a big integer
            number = float(text)
        except ValueError:
            number = math.nan
        value = int(number) if math.isfinite(number) and number.is_integer() else 0
    if value <= 0:
        raise ValueError(f"{MAX_GRID_CELLS_ENV} must be a positive integer, got {raw!r}")
    return value


def _held_bytes(obj) -> int:
    """Bytes of the arrays ``obj`` holds, directly or in its attributes' attributes."""
    total = 0
    for value in vars(obj).values():
        if isinstance(value, np.ndarray):
            total += value.nbytes
        elif hasattr(value, "__dict__"):
            total += sum(v.nbytes for v in vars(value).values() if isinstance(v, np.ndarray))
    return total


def mapper_bytes_per_cell() -> int:
    """Return the bytes per cell a fresh ``fusion.Mapper`` holds, before any map is drawn.

    Measured on a one-cell Mapper (which any limit admits), so it follows
    whatever layers its Bayes and DS grids keep.
    """
    from .mapper import Mapper  # imported when needed: the mapper imports this module

    return _held_bytes(Mapper(GridSpec((0.0, 0.0), 1.0, (1, 1))))


def _gib(nbytes: int) -> str:
    return f"{nbytes / 2**30:,.1f} GiB"


def _check_grid_size(rows: int, cols: int) -> None:
    cells = rows * cols
    limit = max_grid_cells()
    if cells > limit:
        raise ValueError(
            f"GridSpec shape ({rows}, {cols}) is {cells:,} cells, over the limit of {limit:,}: "
            f"one float32 layer would take {_gib(4 * cells)} and a Mapper's grids "
            f"{_gib(mapper_bytes_per_cell() * cells)}; use a coarser resolution or a smaller "
            f"area, or raise the limit with the environment variable {MAX_GRID_CELLS_ENV}"
        )


def _real(value) -> float | None:
    """``value`` as a float if it is a real number (Python or numpy, 0-d arrays too), else None.

    Strings, bools and complex numbers are refused rather than coerced.
    """
    if isinstance(value, (bool, np.bool_, str, bytes)):
        return None
    if isinstance(value, numbers.Real):
        return float(value)
    arr = np.asarray(value) if isinstance(value, np.ndarray) else None
    if arr is None or arr.shape != () or arr.dtype.kind not in "iuf":
        return None
    return float(arr)


def _whole(value) -> int | None:
    """``value`` as an int if it is an integer (or an integral float), else None."""
    if isinstance(value, (bool, np.bool_)):
        return None
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, np.ndarray) and value.shape == () and value.dtype.kind in "iu":
        return int(value)
    number = _real(value)
    if number is None or not math.isfinite(number) or not number.is_integer():
        return None
    return int(number)


def _pair(value) -> tuple | None:
    """``value`` as a 2-tuple if it is a sequence (or 1-D array) of two items, else None."""
    if isinstance(value, (str, bytes)):
        return None
    try:
        items = tuple(value)
    except TypeError:
        return None
    return items if len(items) == 2 else None


def _as_pose_array(value, n: int | None, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3 or (n is not None and arr.shape[0] != n):
        want = f"({n}, 3)" if n is not None else "(n, 3)"
        raise ValueError(f"{name} must have shape {want} (x, y, theta), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return arr


@dataclass(frozen=True)
class GridSpec:
    """Geometry of a 2-D grid: where it lies in the world and how fine it is.

    Parameters
    ----------
    origin : tuple of float
        World ``(x, y)`` of the lower-left corner of cell ``(0, 0)``, metres.
    resolution : float
        Cell edge length, metres (> 0).
    shape : tuple of int
        ``(rows, cols)``; rows run along +y, columns along +x. At most
        :func:`max_grid_cells` cells in all.

    Raises
    ------
    ValueError
        An origin that is not two finite numbers, a resolution that is not a
        finite number > 0, a shape that is not two positive integers, or more
        cells than :func:`max_grid_cells` allows (the message gives the size
        in cells and bytes and how to raise the limit). Every grid in
        sonarsift is allocated from a ``GridSpec``, so this one check bounds
        them all.

    Examples
    --------
    >>> spec = GridSpec(origin=(0.0, 0.0), resolution=0.5, shape=(4, 6))
    >>> spec.world_to_cell(1.2, 0.3)
    (array(0), array(2))
    >>> [float(v) for v in spec.cell_to_world(0, 2)]
    [1.25, 0.25]
    """

    origin: tuple[float, float]
    resolution: float
    shape: tuple[int, int]

    def __post_init__(self) -> None:
        origin = _pair(self.origin)
        xy = None if origin is None else [_real(v) for v in origin]
        if xy is None or None in xy or not all(math.isfinite(v) for v in xy):
            raise ValueError(
                f"GridSpec origin must be two finite numbers (x, y), got {self.origin!r}"
            )
        res = _real(self.resolution)
        if res is None or not (math.isfinite(res) and res > 0):
            raise ValueError(
                f"GridSpec resolution must be a finite number > 0, got {self.resolution!r}"
            )
        shape = _pair(self.shape)
        rc = None if shape is None else [_whole(v) for v in shape]
        if rc is None or None in rc or min(rc) <= 0:
            raise ValueError(
                f"GridSpec shape must be two positive integers (rows, cols), got {self.shape!r}"
            )
        (ox, oy), (rows, cols) = xy, rc
        _check_grid_size(rows, cols)
        object.__setattr__(self, "origin", (ox, oy))
        object.__setattr__(self, "resolution", res)
        object.__setattr__(self, "shape", (rows, cols))

    @classmethod
    def from_bounds(
        cls, xmin: float, ymin: float, xmax: float, ymax: float, resolution: float
    ) -> GridSpec:
        """Smallest grid of ``resolution`` covering the box, its origin at ``(xmin, ymin)``.

        Raises
        ------
        ValueError
            Bounds that are not finite numbers or enclose nothing, a
            resolution that is not a finite number > 0, or a grid over the
            size limit (:func:`max_grid_cells`).
        """
        box = [_real(v) for v in (xmin, ymin, xmax, ymax)]
        if None in box or not all(math.isfinite(v) for v in box):
            raise ValueError(
                f"GridSpec.from_bounds: bounds must be finite numbers, got "
                f"({xmin!r}, {ymin!r}) – ({xmax!r}, {ymax!r})"
            )
        x0, y0, x1, y1 = box
        if not (x1 > x0 and y1 > y0):
            raise ValueError(f"GridSpec.from_bounds: empty bounds ({x0}, {y0}) – ({x1}, {y1})")
        res = _real(resolution)
        if res is None or not (math.isfinite(res) and res > 0):
            raise ValueError(
                f"GridSpec.from_bounds: resolution must be a finite number > 0, got "
                f"{resolution!r}"
            )
        ncols, nrows = (x1 - x0) / res - 1e-9, (y1 - y0) / res - 1e-9
        if not (math.isfinite(ncols) and math.isfinite(nrows)):
            # Too many cells to count in a float: far over any limit.
            raise ValueError(
                f"GridSpec.from_bounds: ({x0}, {y0}) – ({x1}, {y1}) at resolution {res} "
                f"has more cells than a float can count, over the limit of "
                f"{max_grid_cells():,} cells; use a coarser resolution or a smaller area"
            )
        cols, rows = math.ceil(ncols), math.ceil(nrows)
        return cls(origin=(x0, y0), resolution=res, shape=(rows, cols))

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(xmin, xmax, ymin, ymax)`` in metres, as matplotlib's ``imshow(extent=...)`` wants."""
        ox, oy = self.origin
        return (ox, ox + self.shape[1] * self.resolution, oy, oy + self.shape[0] * self.resolution)

    def contains(self, x, y) -> np.ndarray:
        """Whether world points lie on the grid (vectorized)."""
        xmin, xmax, ymin, ymax = self.extent
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        return (x >= xmin) & (x < xmax) & (y >= ymin) & (y < ymax)

    def in_bounds(self, row, col) -> np.ndarray:
        """Whether cell indices lie on the grid (vectorized)."""
        row = np.asarray(row)
        col = np.asarray(col)
        return (row >= 0) & (row < self.shape[0]) & (col >= 0) & (col < self.shape[1])

    def world_to_cell(self, x, y, *, check: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Cell ``(row, col)`` under world points ``(x, y)`` (vectorized).

        Parameters
        ----------
        x, y : array_like
            World coordinates, metres, broadcast together.
        check : bool, default True
            Raise ``ValueError`` if any point is off the grid or not finite.
            With ``check=False`` off-grid points give out-of-range indices
            (never wrapped), to be masked with :meth:`in_bounds`.

        Returns
        -------
        (row, col) : tuple of int64 arrays
            Usable directly as ``grid[spec.world_to_cell(x, y)]``.
        """
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        if check:
            if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
                raise ValueError("world_to_cell got NaN or infinite coordinates")
            inside = self.contains(x, y)
            if not np.all(inside):
                bad = np.argwhere(~np.broadcast_to(inside, np.broadcast(x, y).shape))[0]
                bx = np.broadcast_to(x, inside.shape)[tuple(bad)]
                by = np.broadcast_to(y, inside.shape)[tuple(bad)]
                xmin, xmax, ymin, ymax = self.extent
                raise ValueError(
                    f"point ({bx:.3f}, {by:.3f}) is outside the grid "
                    f"[{xmin:.3f}, {xmax:.3f}) x [{ymin:.3f}, {ymax:.3f})"
                )
        ox, oy = self.origin
        col = np.floor((x - ox) / self.resolution)
        row = np.floor((y - oy) / self.resolution)
        # Non-finite inputs (only reachable with check=False) map to -1: off-grid.
        col = np.where(np.isfinite(col), col, -1).astype(np.int64)
        row = np.where(np.isfinite(row), row, -1).astype(np.int64)
        return row, col

    def cell_to_world(self, row, col) -> tuple[np.ndarray, np.ndarray]:
        """World ``(x, y)`` of cell centres (vectorized; no bounds check)."""
        ox, oy = self.origin
        row = np.asarray(row, dtype=np.float64)
        col = np.asarray(col, dtype=np.float64)
        return ox + (col + 0.5) * self.resolution, oy + (row + 0.5) * self.resolution

    def cell_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """``(X, Y)`` arrays of shape ``shape`` with every cell centre."""
        rows, cols = np.indices(self.shape)
        return self.cell_to_world(rows, cols)


def check_sonar_geometry(aperture, min_range, max_range, *,
                         owner: str = "SonarScan") -> tuple[float, float, float]:
    """Return a sonar's geometry ``(aperture, min_range, max_range)`` as checked floats.

    The geometry is the hardware's, so it travels with the readings
    (:class:`SonarScan`) rather than with the inverse model
    (``fusion.SonarModel``); the sonar kernels take it as given, so it must
    be finite.

    Parameters
    ----------
    aperture : float
        Full cone angle Ψ, radians, in (0, π).
    min_range, max_range : float
        Blind zone μ ≥ 0 and maximum range R_max > μ, metres.
    owner : str
        What the values belong to, for the error message.

    Raises
    ------
    ValueError
        A value that is not a finite real number, or one out of range.
    """
    values = []
    for name, value in (("aperture", aperture), ("min_range", min_range),
                        ("max_range", max_range)):
        number = _real(value)
        if number is None or not math.isfinite(number):
            raise ValueError(f"{owner}.{name} must be a finite number (not NaN or infinite), "
                             f"got {value!r}")
        values.append(number)
    aperture, min_range, max_range = values
    if not 0.0 < aperture < math.pi:
        raise ValueError(f"{owner}.aperture must be in (0, pi) radians, got {aperture}")
    if not 0.0 <= min_range < max_range:
        raise ValueError(f"{owner} needs 0 <= min_range < max_range, got {min_range}, "
                         f"{max_range}")
    return aperture, min_range, max_range


@dataclass(frozen=True, eq=False)
class SonarScan:
    """One reading of a sonar ring.

    Parameters
    ----------
    ranges : (n,) float64
        First-echo range of each sonar, metres. A reading with no echo holds
        ``max_range`` and is flagged in ``no_echo``.
    poses : (n, 3) float64
        World pose ``(x, y, θ)`` of each transducer (θ its acoustic axis).
    aperture : float
        Full cone angle Ψ, radians, in (0, π).
    min_range, max_range : float
        Blind zone μ and maximum range R_max, metres (0 ≤ μ < R_max, finite).
        With the aperture, the sonar's geometry: the inverse model
        (``fusion.SonarModel``) takes it from the scan.
    no_echo : (n,) bool
        Readings that got no echo inside ``max_range``.
    time : float
        Timestamp, seconds.

    Raises
    ------
    ValueError
        A geometry :func:`check_sonar_geometry` refuses, poses that are not
        ``(n, 3)`` finite numbers, or a ``no_echo`` of another length.
    """

    ranges: np.ndarray
    poses: np.ndarray
    aperture: float
    min_range: float
    max_range: float
    no_echo: np.ndarray = field(default=None)  # type: ignore[assignment]
    time: float = 0.0

    def __post_init__(self) -> None:
        aperture, min_range, max_range = check_sonar_geometry(
            self.aperture, self.min_range, self.max_range)
        ranges = np.asarray(self.ranges, dtype=np.float64).reshape(-1)
        n = ranges.shape[0]
        poses = _as_pose_array(self.poses, n, "SonarScan.poses")
        if self.no_echo is None:
            no_echo = ranges >= max_range
        else:
            no_echo = np.asarray(self.no_echo, dtype=bool).reshape(-1)
            if no_echo.shape != (n,):
                raise ValueError(f"SonarScan.no_echo must have shape ({n},), got {no_echo.shape}")
        object.__setattr__(self, "ranges", ranges)
        object.__setattr__(self, "poses", poses)
        object.__setattr__(self, "no_echo", no_echo)
        object.__setattr__(self, "aperture", aperture)
        object.__setattr__(self, "min_range", min_range)
        object.__setattr__(self, "max_range", max_range)
        object.__setattr__(self, "time", float(self.time))

    def __len__(self) -> int:
        return self.ranges.shape[0]


@dataclass(frozen=True, eq=False)
class StereoFrame:
    """A rectified stereo pair with its calibration and poses.

    Parameters
    ----------
    left, right : (H, W, 3) uint8
        RGB images of the left and right cameras (same size).
    intrinsics : tuple of float
        ``(fx, fy, cx, cy)`` in pixels, shared by both cameras.
    baseline : float
        Distance between the optical centres, metres (> 0); the right camera
        sits at +baseline along the left camera's x axis.
    left_pose, right_pose : (4, 4) float64
        World-from-camera transforms, OpenCV optical frame.
    time : float
        Timestamp, seconds.
    """

    left: np.ndarray
    right: np.ndarray
    intrinsics: tuple[float, float, float, float]
    baseline: float
    left_pose: np.ndarray
    right_pose: np.ndarray
    time: float = 0.0

    def __post_init__(self) -> None:
        left = np.asarray(self.left)
        right = np.asarray(self.right)
        if left.shape != right.shape:
            raise ValueError(
                f"stereo images differ in size: left {left.shape}, right {right.shape}"
            )
        if left.ndim not in (2, 3):
            raise ValueError(f"stereo images must be (H, W) or (H, W, 3), got {left.shape}")
        if len(self.intrinsics) != 4 or not all(np.isfinite(self.intrinsics)):
            raise ValueError(f"intrinsics must be four finite numbers, got {self.intrinsics!r}")
        if not (np.isfinite(self.baseline) and self.baseline > 0):
            raise ValueError(f"baseline must be > 0, got {self.baseline!r}")
        for name in ("left_pose", "right_pose"):
            pose = np.asarray(getattr(self, name), dtype=np.float64)
            if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
                raise ValueError(f"{name} must be a finite 4x4 transform, got shape {pose.shape}")
            object.__setattr__(self, name, pose)
        object.__setattr__(self, "intrinsics", tuple(float(v) for v in self.intrinsics))
        object.__setattr__(self, "baseline", float(self.baseline))
        object.__setattr__(self, "time", float(self.time))


@dataclass(frozen=True, eq=False)
class Landmarks:
    """Triangulated stereo landmarks in the world frame.

    Parameters
    ----------
    points : (n, 3) float64
        World positions, metres.
    cov : (n, 3, 3) float64
        World-frame covariance of each point.
    camera : (3,) float64
        World position of the left camera centre: where free-space rays start.
    time : float
        Timestamp, seconds.
    """

    points: np.ndarray
    cov: np.ndarray
    camera: np.ndarray
    time: float = 0.0

    def __post_init__(self) -> None:
        pts = np.asarray(self.points, dtype=np.float64).reshape(-1, 3)
        cov = np.asarray(self.cov, dtype=np.float64).reshape(-1, 3, 3)
        cam = np.asarray(self.camera, dtype=np.float64).reshape(3)
        if cov.shape[0] != pts.shape[0]:
            raise ValueError(f"Landmarks: {pts.shape[0]} points but {cov.shape[0]} covariances")
        if not (np.all(np.isfinite(pts)) and np.all(np.isfinite(cov)) and np.all(np.isfinite(cam))):
            raise ValueError("Landmarks contain NaN or infinite values")
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "cov", cov)
        object.__setattr__(self, "camera", cam)
        object.__setattr__(self, "time", float(self.time))

    def __len__(self) -> int:
        return self.points.shape[0]

    @classmethod
    def empty(cls, camera=(0.0, 0.0, 0.0), time: float = 0.0) -> Landmarks:
        """No landmarks (a frame where nothing matched)."""
        return cls(np.zeros((0, 3)), np.zeros((0, 3, 3)), np.asarray(camera, float), time)


@dataclass(frozen=True, eq=False)
class CellEvidence:
    """Sparse sensor evidence for a set of distinct cells of one grid.

    Parameters
    ----------
    index : (k,) int64
        Flat (C-order) cell indices into a grid of the matching ``GridSpec``;
        each cell at most once (OctoMap's rule: within one frame a hit wins
        over a free observation of the same cell).
    phi_o, phi_e : (k,) float32
        Occupied and empty evidence Φ_o, Φ_e in [0, m_max], Φ_o + Φ_e ≤ 1.
    """

    index: np.ndarray
    phi_o: np.ndarray
    phi_e: np.ndarray

    def __post_init__(self) -> None:
        idx = np.asarray(self.index, dtype=np.int64).reshape(-1)
        po = np.asarray(self.phi_o, dtype=np.float32).reshape(-1)
        pe = np.asarray(self.phi_e, dtype=np.float32).reshape(-1)
        if not (idx.shape == po.shape == pe.shape):
            raise ValueError(
                f"CellEvidence arrays differ in length: {idx.shape}, {po.shape}, {pe.shape}"
            )
        object.__setattr__(self, "index", idx)
        object.__setattr__(self, "phi_o", po)
        object.__setattr__(self, "phi_e", pe)

    def __len__(self) -> int:
        return self.index.shape[0]

    @classmethod
    def empty(cls) -> CellEvidence:
        """Evidence for no cell."""
        return cls(np.zeros(0, np.int64), np.zeros(0, np.float32), np.zeros(0, np.float32))
