"""Figures of the paper's experiment (Figs. 5–9), the ground truth, and the sweep plots.

matplotlib with the Agg backend only (no display needed). Every grid is drawn
with ``origin="lower"`` and its ``GridSpec.extent``, so rows run along +y.
Every function writes one PNG atomically (temporary file, then ``os.replace``).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np

__all__ = [
    "CAPTIONS",
    "FIGURES",
    "plot_ground_truth",
    "plot_map_figure",
    "plot_maps_overview",
    "plot_sweep",
    "save_figure",
]

#: Paper figure number, file name and title of each planning map.
FIGURES = {
    "bayes_fused": ("5", "fig5_bayes_fused.png", "Bayes fusion of sonar and SIFT grids"),
    "ds_m_o": ("6", "fig6_ds_m_o.png", "Dempster-Shafer fused m(o)"),
    "ds_m_e": ("7", "fig7_ds_m_e.png", "Dempster-Shafer fused m(e)"),
    "ds_m_oe": ("8", "fig8_ds_m_oe.png", "Dempster-Shafer fused m(o,e)"),
    "ds_fused": ("9", "fig9_ds_pignistic.png", "Dempster-Shafer masses as one map: BetP(o)"),
}

#: Colour conventions of each map (the paper's, Figs. 5–9), used in the figure and the report.
CAPTIONS = {
    "bayes_fused": "Grey scale P(occupied): white = occupied (1), black = empty (0), "
                   "grey = unknown (0.5), as the paper's Fig. 5.",
    "ds_m_o": "Grey scale m(o): white = occupied mass; black = no occupied mass "
              "(empty or no evidence), as Fig. 6. Planned on with m(o) as P(occupied).",
    "ds_m_e": "Grey scale m(e): white = empty mass; black = no empty mass (occupied or "
              "no evidence), as Fig. 7. Planned on with 1 - m(e) as P(occupied).",
    "ds_m_oe": "Grey scale m(o,e): white = ignorance (no evidence); black = known, as "
               "Fig. 8. Planned on with max(m(o), m(o,e)) as P(occupied).",
    "ds_fused": "Grey scale BetP(o) = m(o) + m(o,e)/2: white = occupied, black = empty, "
                "grey = unknown, as Fig. 9.",
}


def save_figure(fig, path: str | os.PathLike, *, dpi: int = 110) -> None:
    """Write ``fig`` to ``path`` as PNG through a temporary file and ``os.replace``."""
    path = os.fspath(path)
    d = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".png", dir=d)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=dpi, format="png")
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    finally:
        plt.close(fig)


def _grid(ax, grid, spec, *, cmap="gray", vmin=0.0, vmax=1.0, title=None):
    im = ax.imshow(np.asarray(grid, dtype=np.float32), origin="lower", extent=spec.extent,
                   cmap=cmap, vmin=vmin, vmax=vmax, interpolation="nearest")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal")
    if title:
        ax.set_title(title, fontsize=9)
    return im


def _start_goal(ax, start, goal):
    if start is not None:
        ax.plot(start[0], start[1], "o", color="tab:green", ms=7, label="start")
    if goal is not None:
        ax.plot(goal[0], goal[1], "*", color="tab:red", ms=11, label="goal")


def plot_ground_truth(path, truth, spec, *, route=None, trajectory=None, start=None,
                      goal=None, title="Ground truth") -> None:
    """Plot the ground truth (black = occupied) with the survey route and the driven track."""
    fig, ax = plt.subplots(figsize=(6.4, 5.4))
    _grid(ax, np.asarray(truth, np.float32), spec, cmap="gray_r", title=title)
    if route is not None and len(route):
        r = np.asarray(route)
        ax.plot(r[:, 0], r[:, 1], "--", color="tab:blue", lw=1, label="survey route")
    if trajectory is not None and len(trajectory):
        t = np.asarray(trajectory)
        ax.plot(t[:, -3], t[:, -2], "-", color="tab:orange", lw=1.2, label="driven (survey)")
    _start_goal(ax, start, goal)
    ax.legend(loc="upper right", fontsize=7)
    fig.text(0.01, 0.01, "Black = occupied in the ground truth, white = free.", fontsize=7)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    save_figure(fig, path)


def _surface(ax, U, spec, stride_cells: int):
    X, Y = spec.cell_centres()
    U = np.asarray(U, dtype=np.float64)
    finite = np.isfinite(U)
    # Obstacle cells hold U = inf (forbidden) and U_rep soars near walls; cap
    # at the median of the admissible cells so the surface shows the valleys
    # the path follows instead of a plateau of walls.
    cap = float(np.percentile(U[finite], 50)) if finite.any() else 1.0
    Z = np.where(finite, np.minimum(U, cap), cap)
    s = max(1, stride_cells)
    ax.plot_surface(X[::s, ::s], Y[::s, ::s], Z[::s, ::s], cmap="viridis", linewidth=0,
                    antialiased=False, rstride=1, cstride=1)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("U")
    return cap


def plot_map_figure(path, name: str, grid, spec, *, truth=None, plan_path=None,
                    trajectory=None, start=None, goal=None, potential=None,
                    status: str | None = None, collision: bool | None = None) -> None:
    """One of the paper's Figs. 5–9: (1) the 2-D map, (2) the path on it, (3) the 3-D potential.

    Parameters
    ----------
    name : str
        Key of :data:`FIGURES` (``bayes_fused``, ``ds_m_o``, ``ds_m_e``, ``ds_m_oe``, ``ds_fused``).
    grid : (H, W)
        The map layer drawn (P(occupied), m(o), m(e), m(o,e) or BetP(o)).
    truth : (H, W) bool, optional
        Ground-truth walls drawn as a red outline in panel (2).
    plan_path : (N, 2), optional
        Planned path; ``trajectory`` (T, 3) the robot's driven track.
    potential : (H, W), optional
        The potential U on the planning map (panel 3).
    """
    number, _, title = FIGURES[name]
    ncols = 3 if potential is not None else 2
    fig = plt.figure(figsize=(5.0 * ncols, 5.0))
    ax1 = fig.add_subplot(1, ncols, 1)
    im = _grid(ax1, grid, spec, title=f"Fig. {number}(1): {title}")
    fig.colorbar(im, ax=ax1, fraction=0.046, pad=0.04)
    ax2 = fig.add_subplot(1, ncols, 2)
    _grid(ax2, grid, spec, title=f"Fig. {number}(2): path ({status or 'no plan'}"
          + (", collision" if collision else "") + ")")
    if truth is not None:
        ax2.contour(*spec.cell_centres(), np.asarray(truth, np.float32), levels=[0.5],
                    colors="tab:red", linewidths=0.6)
    if plan_path is not None and len(plan_path) > 1:
        p = np.asarray(plan_path)
        ax2.plot(p[:, 0], p[:, 1], "-", color="tab:cyan", lw=1.6, label="planned")
    if trajectory is not None and len(trajectory) > 1:
        t = np.asarray(trajectory)
        ax2.plot(t[:, 0], t[:, 1], ":", color="tab:orange", lw=1.4, label="driven (MuJoCo)")
    _start_goal(ax2, start, goal)
    ax2.legend(loc="upper right", fontsize=7)
    if potential is not None:
        ax3 = fig.add_subplot(1, ncols, 3, projection="3d")
        stride = max(1, round(max(spec.shape) / 80))
        _surface(ax3, potential, spec, stride)
        ax3.set_title(f"Fig. {number}(3): potential U = U_att + U_rep", fontsize=9)
    fig.text(0.01, 0.01, CAPTIONS[name] + " Red outline: ground-truth obstacles.", fontsize=7)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    save_figure(fig, path)


def plot_maps_overview(path, maps: dict, spec, keys: Sequence[str] | None = None,
                       title: str = "Maps") -> None:
    """Plot a grid of panels, one per map layer (values in [0, 1], grey scale, white = high)."""
    keys = [k for k in (keys or sorted(maps)) if k in maps]
    n = len(keys)
    cols = min(3, max(1, n))
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.4 * cols, 3.9 * rows), squeeze=False)
    for ax, key in zip(axes.ravel(), keys, strict=False):
        layer = np.asarray(maps[key], dtype=np.float32)
        vmax = 1.0 if key != "ds_conflict" else max(1e-6, float(np.nanmax(layer)))
        im = _grid(ax, layer, spec, vmax=vmax, title=key)
        fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    fig.suptitle(title)
    fig.text(0.01, 0.005, "Grey scale, white = high value: P(occupied) for bayes_*, "
             "BetP(o) for ds_sonar/ds_sift/ds_fused, masses for ds_m_*, K for ds_conflict.",
             fontsize=7)
    fig.tight_layout(rect=(0, 0.02, 1, 0.97))
    save_figure(fig, path)


def plot_sweep(path, rows: list[dict], metrics: Sequence[str]) -> None:
    """Box plots of each metric per variant across scenes × seeds."""
    variants = sorted({(r["method"], r["sensors"]) for r in rows})
    n = len(metrics)
    cols = min(3, n)
    nrows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(nrows, cols, figsize=(4.6 * cols, 3.6 * nrows), squeeze=False)
    for ax, metric in zip(axes.ravel(), metrics, strict=False):
        data, labels = [], []
        for method, sensors in variants:
            vals = np.asarray([float(r[metric]) for r in rows
                               if r["method"] == method and r["sensors"] == sensors
                               and r.get(metric) not in (None, "")], dtype=float)
            data.append(vals[np.isfinite(vals)])
            labels.append(f"{method}\n{sensors}")
        ax.boxplot(data, tick_labels=labels) if _has_tick_labels() else ax.boxplot(
            data, labels=labels)
        ax.set_title(metric, fontsize=9)
        ax.tick_params(axis="x", labelsize=7)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    fig.tight_layout()
    save_figure(fig, path)


def _has_tick_labels() -> bool:
    major, minor = (int(v) for v in matplotlib.__version__.split(".")[:2])
    return (major, minor) >= (3, 9)
