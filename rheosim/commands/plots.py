"""PNG figures (matplotlib's Agg canvas, no pyplot): plate force with residuals, a schedule's
force and position, force against travel, shapes with markers, the mesh.

Lengths are drawn in mm and forces in N so that the axes read naturally for a lab-sized body;
all inputs are SI (m, s, N); units in every axis label. One look for all
(:mod:`rheosim.commands.plot_style`: sizes, line widths, colours, 200 dpi; constrained layout,
aligned y labels, legends outside the axes). Each function writes one PNG atomically and
returns its path.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure

from rheosim.commands.plot_style import (
    EXTRA,
    MEASURED,
    SHAPE_STYLES,
    SIMULATED,
    new_figure,
    save,
    styled,
)

_MM = 1e3  # m -> mm for display
PHASE_COLORS = {"push": "#fde0c5", "hold": "#d6e6f5", "recovery": "#e2f0d9"}
#: shading of a schedule's phases by kind (move down/up, hold, creep, file or sine path, release)
STEP_COLORS = {"down": "#fde0c5", "up": "#f5e6f7", "hold": "#d6e6f5", "force": "#fff4c2",
               "path": "#e8e8e8", "release": "#e2f0d9"}
STEP_LABELS = {"down": "down", "up": "up", "force": "creep"}
#: at most this many measured points drawn per panel (a readable cloud, not a solid band)
MAX_POINTS = 1500


def _save(fig: Figure, path: Path | str) -> Path:
    return save(fig, path)


def _new(figsize: tuple[float, float]) -> Figure:
    return new_figure(figsize)


def _thin(n: int) -> int:
    return max(1, n // MAX_POINTS)


def _residuals(ax, exp_time: np.ndarray, exp_force: np.ndarray, time: np.ndarray,
               force: np.ndarray) -> None:
    """Measured − simulated force (N) at the measured times (the simulation interpolated)."""
    r = exp_force - np.interp(exp_time, time, force)
    step = _thin(exp_time.size)
    ax.plot(exp_time[::step], r[::step], ".", color=MEASURED, zorder=2)
    ax.axhline(0.0, color=SIMULATED, lw=1.0, zorder=3)
    ax.grid(True)
    lim = float(np.nanmax(np.abs(r))) if r.size else 1.0
    ax.set_ylim(-1.1 * lim, 1.1 * lim)


def boundary_edges(triangles: np.ndarray) -> np.ndarray:
    """Edges (pairs of node indices) that belong to exactly one triangle, shape (n_edges, 2)."""
    e = np.sort(triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    uniq, count = np.unique(e, axis=0, return_counts=True)
    return uniq[count == 1]


def _shade_phases(ax, push_time: float, hold_time: float, end_time: float) -> None:
    spans = [("push", 0.0, push_time), ("hold", push_time, push_time + hold_time),
             ("recovery", push_time + hold_time, end_time)]
    lo, hi = ax.get_xlim()
    for name, a, b in spans:
        if b > a:
            ax.axvspan(a, b, color=PHASE_COLORS[name], zorder=0, lw=0)
            mid = 0.5 * (max(a, lo) + min(b, hi))
            if min(b, hi) - max(a, lo) > 0.08 * (hi - lo):  # label only bands wide enough
                ax.text(mid, 0.97, name, transform=ax.get_xaxis_transform(), ha="center",
                        va="top", fontsize=8, color="0.35")


@styled
def plot_force(path: Path | str, time: np.ndarray, force: np.ndarray, push_time: float,
               hold_time: float,
               experiment: tuple[np.ndarray | None, np.ndarray | None] | None = None,
               extra: Sequence[tuple[str, np.ndarray, np.ndarray]] = (),
               title: str = "Plate force") -> Path:
    """Plate force vs time: simulation (line), experiment (dots), phases shaded; with measured
    data a residual panel (measured − simulated, N) under each force panel.

    Two columns: the whole run, and a zoom on the push and the start of holding (the push is
    short against the run, yet it holds the peak and the fast layers' response).

    Parameters
    ----------
    time, force : simulated force, s and N, shape (N,).
    push_time, hold_time : t_p and t_h, s (for the shaded phases).
    experiment : (time, force) measured, s and N (optional; either may be None).
    extra : further (label, time, force) curves, e.g. the analytic Eqs. 31-32 force.
    """
    exp_time, exp_force = experiment if experiment is not None else (None, None)
    measured = exp_time is not None and exp_force is not None
    fig = _new((7.2, 4.4 if measured else 3.4))
    grid = fig.subplots(2 if measured else 1, 2, width_ratios=[2, 1], sharey="row",
                        sharex="col", height_ratios=[3, 1] if measured else None, squeeze=False)
    end = float(max(time[-1], exp_time[-1] if exp_time is not None else 0.0))
    zoom = min(end, push_time + max(push_time, min(hold_time, 3 * push_time)))
    for col, xmax in enumerate((end, zoom)):
        ax = grid[0, col]
        ax.set_xlim(0, xmax)
        if measured:
            sel = exp_time <= xmax
            step = _thin(int(sel.sum()))
            ax.plot(exp_time[sel][::step], exp_force[sel][::step], ".", color=MEASURED,
                    label="experiment", zorder=2)
        ax.plot(time, force, "-", color=SIMULATED, label="FE simulation", zorder=3)
        for (label, t, f), color in zip(extra, EXTRA, strict=False):
            ax.plot(t, f, "--", lw=1.2, color=color, label=label, zorder=3)
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.grid(True)
        _shade_phases(ax, push_time, hold_time, end)
        if measured:
            _residuals(grid[1, col], exp_time[sel], exp_force[sel], time, force)
        grid[-1, col].set_xlabel("time t (s)")
    grid[0, 0].set_ylabel("plate force F (N)")
    if measured:
        grid[1, 0].set_ylabel("meas. − sim. (N)")
    grid[0, 0].set_title(title)
    grid[0, 1].set_title("push and early hold")
    fig.align_ylabels(grid[:, 0])
    handles, labels = grid[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=len(labels))
    return _save(fig, path)


@styled
def plot_shapes(path: Path | str, triangles: np.ndarray, initial: np.ndarray,
                held: np.ndarray | Sequence[tuple[str, str, np.ndarray]], final: np.ndarray,
                markers: dict[str, np.ndarray] | None = None,
                simulated: dict[str, np.ndarray] | None = None,
                title: str | tuple[str, bool] = "Initial, held and final shapes") -> Path:
    """Outlines of the initial, held (or most compressed and held) and final shapes, with
    measured and simulated markers.

    Parameters
    ----------
    triangles : (n_tri, 3) node indices.
    initial, final : (n_nodes, 2) node positions, m.
    held : the held shape, (n_nodes, 2) m, labelled "held (end of holding)"; or the outlines
        to draw between the initial and the final shape as (role, label, (n_nodes, 2) m) with
        role "compressed" (dashed) or "held" — a schedule's most compressed shape, and its
        held shape only where it differs from the final one.
    markers : optional {'initial', 'held', 'final'} → (M, 2) measured marker positions, m.
    simulated : optional {'held', 'final'} → (M, 2) simulated positions of the same markers
        (the FE displacement interpolated at the measured initial positions), m; drawn as
        filled dots inside the measured (hollow) symbols, so a miss shows as a gap.
    title : the title, or (title, axisymmetric): axisymmetric shapes are r–z half-sections,
        drawn with their mirror image as the silhouette a side camera sees (the axis edges left
        out, the axis dash-dotted), axes r and z.
    """
    title, axisymmetric = (title, False) if isinstance(title, str) else title
    fig = _new((6.4, 3.8))
    ax = fig.add_subplot()
    edges = boundary_edges(triangles)
    if axisymmetric:  # the axis is not an outline: leave its edges out
        on_axis = np.abs(initial[:, 0]) <= 1e-9 * float(np.ptp(initial))
        edges = edges[~(on_axis[edges[:, 0]] & on_axis[edges[:, 1]])]
    middle = ([("held", "held (end of holding)", held)] if isinstance(held, np.ndarray)
              else list(held))
    outlines = [("initial", "initial", initial), *middle, ("final", "final", final)]
    for role, label, pos in outlines:
        color, ls = SHAPE_STYLES[role]
        ax.add_collection(LineCollection(pos[edges] * _MM, colors=color, linestyles=ls,
                                         label=label))
        if axisymmetric:
            ax.add_collection(LineCollection(pos[edges] * _MM * [-1.0, 1.0], colors=color,
                                             linestyles=ls))
    if markers is not None:
        kinds = [("initial", "o"), ("held", "s"), ("final", "^")]
        for key, marker in kinds:
            p = markers[key] * _MM
            ax.plot(p[:, 0], p[:, 1], marker, ms=4.0, mfc="none", mec=SHAPE_STYLES[key][0],
                    mew=0.9, ls="none", label=f"measured markers, {key}")
    if simulated is not None:
        for key in ("held", "final"):
            p = simulated[key] * _MM
            ax.plot(p[:, 0], p[:, 1], "o", ms=1.8, color=SHAPE_STYLES[key][0], ls="none",
                    label=f"simulated markers, {key}")
    every = [pos for _, _, pos in outlines]
    lo = np.min([x.min(0) for x in every], axis=0) * _MM
    hi = np.max([x.max(0) for x in every], axis=0) * _MM
    if axisymmetric:
        lo[0] = -hi[0]
        ax.axvline(0.0, color="0.5", lw=0.6, ls="-.")
    pad = 0.04 * (hi - lo).max()
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("r (mm, silhouette)" if axisymmetric else "x (mm)")
    ax.set_ylabel("z (mm)" if axisymmetric else "y (mm)")
    ax.set_title(title)
    fig.legend(loc="outside lower center", ncols=3 if simulated is None else 4)
    return _save(fig, path)


@styled
def plot_mesh(path: Path | str, nodes: np.ndarray, triangles: np.ndarray,
              plate: tuple[float, float] | None = None, title: str | None = None,
              axisymmetric: bool = False) -> Path:
    """The triangle mesh (mm), with the plate's extent on the top surface when given.

    Parameters
    ----------
    nodes : (n_nodes, 2) m. triangles : (n_tri, 3).
    plate : (x_min, x_max) of the plate, m (axisymmetric: drawn from the axis out).
    axisymmetric : the mesh is the r–z half-section (axes r, z; the axis dash-dotted).
    """
    fig = _new((6.4, 2.8))
    ax = fig.add_subplot()
    p = nodes * _MM
    ax.triplot(p[:, 0], p[:, 1], triangles, color="0.3", lw=0.5)
    if plate is not None:
        top = p[:, 1].max()
        span = np.array(plate) * _MM
        if axisymmetric:
            span = np.array([0.0, span[1]])
        ax.plot(span, [top, top], color=SIMULATED, lw=4, solid_capstyle="butt", label="plate")
        fig.legend(loc="outside lower center")
    if axisymmetric:
        ax.axvline(0.0, color="0.5", lw=0.6, ls="-.")
    ax.set_aspect("equal")
    ax.set_xlabel("r (mm)" if axisymmetric else "x (mm)")
    ax.set_ylabel("z (mm)" if axisymmetric else "y (mm)")
    ax.set_title(title or f"Mesh: {len(nodes)} nodes, {len(triangles)} triangles")
    return _save(fig, path)


@styled
def plot_schedule(path: Path | str, time: np.ndarray, force: np.ndarray,
                  position: np.ndarray | None, phases: Sequence[tuple[str, str, float, float]],
                  experiment: tuple[np.ndarray | None, ...] | None = None,
                  title: str = "Plate force and position") -> Path:
    """A schedule's plate force (top), with measured data the residual measured − simulated
    (middle), and the plate position (bottom) vs time, steps shaded.

    Parameters
    ----------
    time, force : simulated force, s and N; position : plate displacement, m (positive down;
        NaN once the plate is taken away), or None.
    phases : (name, shading kind: a key of ``STEP_COLORS``, start s, end s) per phase.
    experiment : (time s, force N, distance m or None), measured (optional).
    """
    exp = tuple(experiment) + (None,) * (3 - len(experiment)) if experiment else (None,) * 3
    measured = exp[0] is not None and exp[1] is not None
    fig = _new((7.2, 5.6 if measured else 4.6))
    axes = fig.subplots(3 if measured else 2, 1, sharex=True,
                        height_ratios=[3, 1, 2] if measured else [3, 2])
    ax_f, ax_d = axes[0], axes[-1]
    if measured:
        step = _thin(exp[0].size)
        ax_f.plot(exp[0][::step], exp[1][::step], ".", color=MEASURED, label="experiment")
        if exp[2] is not None:
            ax_d.plot(exp[0][::step], _MM * exp[2][::step], ".", color=MEASURED)
        _residuals(axes[1], exp[0], exp[1], time, force)
        axes[1].set_ylabel("meas. − sim. (N)")
    ax_f.plot(time, force, "-", color=SIMULATED, label="FE simulation")
    if position is not None:  # the same colour as the simulated force: one legend for both
        ax_d.plot(time, _MM * position, "-", color=SIMULATED)
    end = float(max(time[-1], exp[0][-1] if exp[0] is not None else 0.0))
    ax_f.set_xlim(0, end)
    for ax in axes:
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.grid(True)
        for _, kind, a, b in phases:
            ax.axvspan(a, b, color=STEP_COLORS.get(kind, "#eeeeee"), zorder=0, lw=0)
    lo, hi = ax_f.get_xlim()
    for _, kind, a, b in phases:  # label only bands wide enough
        if min(b, hi) - max(a, lo) > 0.1 * (hi - lo):
            ax_f.text(0.5 * (max(a, lo) + min(b, hi)), 1.01, STEP_LABELS.get(kind, kind),
                      transform=ax_f.get_xaxis_transform(), ha="center", va="bottom",
                      fontsize=8, color="0.35")  # above the panel: never on the data
    ax_d.invert_yaxis()  # down is down: the plate's travel into the body
    ax_f.set_ylabel("plate force F (N)")
    ax_d.set_ylabel("plate travel d (mm)")
    ax_d.set_xlabel("time t (s)")
    ax_f.set_title(title, pad=16)
    fig.align_ylabels(axes)
    handles, labels = ax_f.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=len(labels))
    return _save(fig, path)


@styled
def plot_force_distance(path: Path | str, position: np.ndarray, force: np.ndarray,
                        experiment: tuple[np.ndarray | None, np.ndarray | None] | None = None,
                        title: str = "Plate force against plate travel") -> Path:
    """Plate force (N) against the plate's travel d (mm, positive down): the curve texture-
    analyser users read first. Samples where the plate is away (NaN) are left out.

    Parameters
    ----------
    position, force : simulated plate displacement (m) and force (N), shape (N,).
    experiment : (distance m, force N) measured (optional; either may be None).
    """
    fig = _new((4.8, 3.8))
    ax = fig.add_subplot()
    if experiment is not None and experiment[0] is not None and experiment[1] is not None:
        d, f = experiment
        ok = np.isfinite(d)
        step = _thin(int(ok.sum()))
        ax.plot(_MM * d[ok][::step], f[ok][::step], ".", color=MEASURED, label="experiment")
    ok = np.isfinite(position)
    ax.plot(_MM * position[ok], force[ok], "-", color=SIMULATED, label="FE simulation")
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.grid(True)
    ax.set_xlabel("plate travel d (mm, down)")
    ax.set_ylabel("plate force F (N)")
    ax.set_title(title)
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=len(labels))
    return _save(fig, path)
