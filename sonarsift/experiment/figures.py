"""Figures of the paper's experiment (Figs. 5–9), the ground truth, and the sweep plots.

matplotlib with the Agg backend only (no display needed). Every grid is drawn
with ``origin="lower"`` and its ``GridSpec.extent``, so rows run along +y.
Every function writes one PNG atomically (temporary file, then ``os.replace``).
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np

from ..fusion.atomic import atomic_file

__all__ = [
    "CAPTIONS",
    "FIGURES",
    "plot_ground_truth",
    "plot_map_figure",
    "plot_maps_overview",
    "plot_paired_differences",
    "plot_sweep",
    "plot_world_overview",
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
    """Write ``fig`` to ``path`` as PNG, atomically (:mod:`sonarsift.fusion.atomic`)."""
    try:
        with atomic_file(path) as fh:
            fig.savefig(fh, dpi=dpi, format="png")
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


def _legend_below(ax, ncol: int = 4) -> None:
    """Legend under the axes, so it never hides part of the map."""
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        ax.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, -0.13),
                  ncol=min(ncol, len(handles)), fontsize=7, frameon=False)


def _start_goal(ax, start, goal):
    if start is not None:
        ax.plot(start[0], start[1], "o", color="tab:green", ms=7, label="start")
    if goal is not None:
        ax.plot(goal[0], goal[1], "*", color="tab:red", ms=11, label="goal")


def _truth_and_survey(ax, truth, spec, route, trajectory, title, *, route_lw=1.0) -> None:
    """Draw the ground truth (black = occupied), the survey route and the driven track."""
    _grid(ax, np.asarray(truth, np.float32), spec, cmap="gray_r", title=title)
    if route is not None and len(route):
        r = np.asarray(route)
        ax.plot(r[:, 0], r[:, 1], "--", color="tab:blue", lw=route_lw, label="survey route")
    if trajectory is not None and len(trajectory):
        t = np.asarray(trajectory)  # (T, 4) t, x, y, θ or (T, 3) x, y, θ
        ax.plot(t[:, -3], t[:, -2], "-", color="tab:orange", lw=1.2, label="driven (survey)")


def plot_ground_truth(path, truth, spec, *, route=None, trajectory=None, start=None,
                      goal=None, title="Ground truth") -> None:
    """Plot the ground truth (black = occupied) with the survey route and the driven track."""
    fig, ax = plt.subplots(figsize=(6.4, 5.4))
    _truth_and_survey(ax, truth, spec, route, trajectory, title, route_lw=1)
    _start_goal(ax, start, goal)
    _legend_below(ax)
    fig.text(0.01, 0.01, "Black = occupied in the ground truth, white = free.", fontsize=7)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    save_figure(fig, path)


def _surface(ax, U, spec, stride_cells: int, U_att=None):
    X, Y = spec.cell_centres()
    U = np.asarray(U, dtype=np.float64)
    finite = np.isfinite(U)
    # Obstacle cells hold U = inf (forbidden) and U_rep soars near walls. Cap
    # a little above the largest attractive potential of the admissible
    # cells: the whole bowl that leads to the goal stays visible, and walls
    # and the repulsive rims show as a flat plateau at the cap (the paper's
    # "mountains"), instead of spikes that squash the bowl flat.
    if U_att is not None and finite.any():
        cap = 1.2 * float(np.max(np.asarray(U_att, dtype=np.float64)[finite]))
    else:
        cap = float(np.percentile(U[finite], 75)) if finite.any() else 1.0
    cap = cap if cap > 0 else 1.0
    Z = np.where(finite, np.minimum(U, cap), cap)
    s = max(1, stride_cells)
    ax.plot_surface(X[::s, ::s], Y[::s, ::s], Z[::s, ::s], cmap="viridis", vmin=0.0, vmax=cap,
                    linewidth=0, antialiased=False, rstride=1, cstride=1)
    ax.set_xlabel("x (m)", fontsize=8)
    ax.set_ylabel("y (m)", fontsize=8)
    ax.set_zlabel(f"U (capped at {cap:.3g})", fontsize=8)
    ax.set_zlim(0.0, cap)
    ax.view_init(elev=50, azim=-115)
    ax.tick_params(labelsize=7)
    return cap


def plot_map_figure(path, name: str, grid, spec, *, truth=None, plan_path=None,
                    trajectory=None, start=None, goal=None, potential=None,
                    potential_att=None, status: str | None = None,
                    collision: bool | None = None) -> None:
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
        The potential U on the planning map (panel 3); ``potential_att`` its
        attractive part U_att, which sets where the surface is capped.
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
    _legend_below(ax2)
    if potential is not None:
        ax3 = fig.add_subplot(1, ncols, 3, projection="3d")
        stride = max(1, round(max(spec.shape) / 80))
        _surface(ax3, potential, spec, stride, potential_att)
        ax3.set_title(f"Fig. {number}(3): potential U = U_att + U_rep", fontsize=9)
    fig.text(0.01, 0.01, CAPTIONS[name] + " Red outline: ground-truth obstacles."
             + (" (3): obstacles and the potential above the cap are drawn at the cap."
                if potential is not None else ""), fontsize=7)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    save_figure(fig, path)


def plot_world_overview(path, truth, spec, *, route=None, trajectory=None, scans=(),
                        frame=None, landmarks=None, start=None, goal=None,
                        title="The world and what the robot measures") -> None:
    """Draw the demo picture: ground truth, survey path, sonar cones and echoes, a stereo pair.

    Parameters
    ----------
    truth : (H, W) bool
        Ground-truth occupancy.
    route, trajectory : optional
        Survey waypoints (N, 2) and the driven track (T, 4) ``t, x, y, θ``.
    scans : sequence of fusion.SonarScan
        Scans whose cones are drawn: each transducer's cone out to its echo
        (solid, echo marked with a dot) or to ``max_range`` when it got none
        (dotted outline, no dot).
    frame : fusion.StereoFrame, optional
        Its left and right images are shown, and its camera's field of view
        is drawn on the map; ``landmarks`` (its SIFT landmarks) as crosses.
    """
    from matplotlib.patches import Wedge

    fig = plt.figure(figsize=(12.0, 7.0))
    gs = fig.add_gridspec(2, 2, width_ratios=(1.5, 1.0), hspace=0.22, wspace=0.08)
    ax = fig.add_subplot(gs[:, 0])
    _truth_and_survey(ax, truth, spec, route, trajectory, title, route_lw=0.8)
    # Not green or red: those mark the start and the goal.
    colours = ("tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:gray")
    for i, scan in enumerate(scans):
        col = colours[i % len(colours)]
        half = np.degrees(float(scan.aperture)) / 2.0
        poses = np.asarray(scan.poses, dtype=np.float64)
        ranges = np.asarray(scan.ranges, dtype=np.float64)
        no_echo = np.asarray(scan.no_echo, dtype=bool)
        for (x, y, th), rng, none in zip(poses, ranges, no_echo, strict=True):
            deg = np.degrees(th)
            ax.add_patch(Wedge((x, y), rng, deg - half, deg + half, facecolor=col,
                               alpha=0.06 if none else 0.18, edgecolor=col, lw=0.4,
                               ls=":" if none else "-"))
        echo = ~no_echo
        ax.plot(poses[echo, 0] + ranges[echo] * np.cos(poses[echo, 2]),
                poses[echo, 1] + ranges[echo] * np.sin(poses[echo, 2]), ".", color=col, ms=4,
                label=f"sonar echoes, t = {float(scan.time):.0f} s")
    if frame is not None:
        pose = np.asarray(frame.left_pose, dtype=np.float64)
        cx_w, cy_w = pose[0, 3], pose[1, 3]
        heading = np.degrees(np.arctan2(pose[1, 2], pose[0, 2]))  # optical z axis, in x-y
        fx, _, cx, _ = (float(v) for v in frame.intrinsics)
        half = np.degrees(np.arctan2(max(cx, frame.left.shape[1] - cx), fx))
        reach = 2.5
        if landmarks is not None and len(landmarks.points):
            # Out to the farthest landmark, so the wedge does not cross the wall it sees.
            d = np.hypot(*(np.asarray(landmarks.points)[:, :2] - (cx_w, cy_w)).T)
            reach = float(np.max(d))
        ax.add_patch(Wedge((cx_w, cy_w), reach, heading - half, heading + half, facecolor="none",
                           edgecolor="tab:cyan", lw=1.2,
                           label=f"camera view, t = {float(frame.time):.0f} s"))
    if landmarks is not None and len(landmarks.points):
        p = np.asarray(landmarks.points)
        ax.plot(p[:, 0], p[:, 1], "x", color="tab:cyan", ms=3, mew=0.8,
                label=f"{len(p)} SIFT landmarks")
    _start_goal(ax, start, goal)
    ax.set_xlim(spec.extent[0], spec.extent[1])
    ax.set_ylim(spec.extent[2], spec.extent[3])
    _legend_below(ax, ncol=3)
    ax.get_legend() and ax.get_legend().set_bbox_to_anchor((0.5, -0.09))
    if frame is not None:
        for k, (img, side) in enumerate(((frame.left, "left"), (frame.right, "right"))):
            axi = fig.add_subplot(gs[k, 1])
            axi.imshow(np.asarray(img))
            axi.set_title(f"{side} camera, t = {float(frame.time):.1f} s "
                          f"(baseline {float(frame.baseline):.2f} m)", fontsize=9)
            axi.axis("off")
    fig.text(0.01, 0.01, "Ground truth: black = occupied, white = free. Sonar cones: "
             "each transducer's cone to its echo (dot); faint dotted cones got no echo "
             "(drawn to max range). Cyan: the stereo pair's horizontal field of view and "
             "the landmarks it gave.", fontsize=7)
    fig.subplots_adjust(left=0.05, right=0.99, top=0.95, bottom=0.2)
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
    """Per variant across scenes × seeds: box plots, or rates as bars for yes/no metrics.

    A yes/no metric (``success``, ``collision``) is drawn as the share of runs
    with its count, since a box plot of 0s and 1s shows a misleading box.
    """
    order = {"sonar": 0, "sift": 1, "fused": 2}
    variants = sorted({(r["method"], r["sensors"]) for r in rows},
                      key=lambda v: (v[0], order.get(v[1], 9), v[1]))
    n = len(metrics)
    cols = min(3, n)
    nrows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(nrows, cols, figsize=(4.6 * cols, 3.6 * nrows), squeeze=False)
    for ax, metric in zip(axes.ravel(), metrics, strict=False):
        data, labels = [], []
        binary = True
        for method, sensors in variants:
            raw = [r.get(metric) for r in rows
                   if r["method"] == method and r["sensors"] == sensors
                   and r.get(metric) not in (None, "")]
            binary = binary and all(isinstance(v, bool | np.bool_) or v in ("True", "False")
                                    for v in raw)
            vals = np.asarray([float(v == "True") if isinstance(v, str) and v in ("True", "False")
                               else float(v) for v in raw], dtype=float)
            data.append(vals[np.isfinite(vals)])
            labels.append(f"{method}\n{sensors}")
        if binary:
            rates = [float(d.mean()) if d.size else 0.0 for d in data]
            x = np.arange(len(data))
            ax.bar(x, rates, color=["tab:blue" if lab.startswith("bayes") else "tab:orange"
                                    for lab in labels])
            for xi, d in zip(x, data, strict=True):
                ax.text(xi, float(d.mean()) if d.size else 0.0, f"{int(d.sum())}/{d.size}",
                        ha="center", va="bottom", fontsize=7)
            ax.set_xticks(x, labels)
            ax.set_ylim(0.0, 1.12)
            ax.set_title(f"{metric} (share of runs)", fontsize=9)
        else:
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


def plot_paired_differences(path, metric: str, variants: Sequence[dict], *, binary: bool = False,
                            higher_is_better: bool = True, min_effect: float = 0.0) -> None:
    """One metric of ``sonarsift compare``: NEW against BASE, and the paired differences.

    Parameters
    ----------
    variants : sequence of dict
        One per variant: ``label``, ``base`` and ``new`` (the paired values,
        in the same task order), ``mean`` (mean difference NEW − BASE),
        ``ci_low``, ``ci_high`` and ``verdict`` (``better``, ``worse`` or
        ``no change``).
    binary : bool
        A yes/no metric: the left panel shows each run's share of tasks
        instead of a scatter of 0s and 1s on top of each other.
    min_effect : float
        Drawn as a shaded band around 0 in the right panel.
    """
    colours = {"worse": "tab:red", "better": "tab:green", "no change": "tab:gray"}
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11.0, 4.4))
    x = np.arange(len(variants))
    labels = [v["label"] for v in variants]
    if binary:
        base = [float(np.mean(v["base"])) if len(v["base"]) else 0.0 for v in variants]
        new = [float(np.mean(v["new"])) if len(v["new"]) else 0.0 for v in variants]
        ax1.bar(x - 0.2, base, 0.4, color="tab:blue", label="BASE")
        ax1.bar(x + 0.2, new, 0.4, color="tab:orange", label="NEW")
        ax1.set_xticks(x, labels)
        ax1.set_ylim(0.0, 1.1)
        ax1.set_ylabel("share of tasks")
        ax1.legend(fontsize=7)
    else:
        lo, hi = np.inf, -np.inf
        for v in variants:
            b, n = np.asarray(v["base"], float), np.asarray(v["new"], float)
            if b.size:
                ax1.plot(b, n, "o", ms=4, alpha=0.8, label=v["label"].replace("\n", " "))
                lo, hi = min(lo, b.min(), n.min()), max(hi, b.max(), n.max())
        if np.isfinite(lo):
            pad = 0.05 * (hi - lo) or 0.05
            ax1.plot([lo - pad, hi + pad], [lo - pad, hi + pad], "--", color="k", lw=0.8)
            ax1.legend(fontsize=7)
        ax1.set_xlabel("BASE")
        ax1.set_ylabel("NEW")
    ax1.set_title(f"{metric}: NEW against BASE", fontsize=9)
    ax1.tick_params(labelsize=7)
    if min_effect > 0:
        ax2.axhspan(-min_effect, min_effect, color="tab:gray", alpha=0.15, lw=0)
    ax2.axhline(0.0, color="k", lw=0.8)
    for xi, v in zip(x, variants, strict=True):
        d = np.asarray(v["new"], float) - np.asarray(v["base"], float)
        col = colours.get(v["verdict"], "tab:gray")
        if d.size:
            # Spread evenly, not at random, so the plot is the same on every run.
            offsets = np.linspace(-0.18, 0.18, d.size) if d.size > 1 else np.zeros(1)
            ax2.plot(xi + offsets, d, ".", color=col, alpha=0.6, ms=5)
        if np.isfinite(v["mean"]):
            lo_, hi_ = v["ci_low"], v["ci_high"]
            yerr = ([[v["mean"] - lo_], [hi_ - v["mean"]]]
                    if np.isfinite(lo_) and np.isfinite(hi_) else None)
            ax2.errorbar(xi, v["mean"], yerr=yerr, fmt="D", color=col, ms=6, capsize=4)
    ax2.set_xticks(x, [f"{lab}\n{v['verdict']}" for lab, v in zip(labels, variants,
                                                                  strict=True)])
    better = "higher" if higher_is_better else "lower"
    ax2.set_ylabel(f"NEW − BASE ({better} is better)")
    ax2.set_title(f"{metric}: paired differences, mean and CI", fontsize=9)
    ax2.tick_params(labelsize=7)
    fig.tight_layout()
    save_figure(fig, path)
