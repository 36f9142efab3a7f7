"""PNG figures (matplotlib's Agg canvas, no pyplot): plate force, shapes with markers, the mesh.

Lengths are drawn in mm and forces in N so that the axes read naturally for a lab-sized body;
all inputs are SI (m, s, N). Each function writes one PNG atomically and returns its path.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure

from rheosim.io.results import atomic_output

_MM = 1e3  # m -> mm for display
_STYLE = {"font.size": 10, "axes.titlesize": 11, "axes.labelsize": 10, "legend.fontsize": 9}
PHASE_COLORS = {"push": "#fde0c5", "hold": "#d6e6f5", "recovery": "#e2f0d9"}
#: shading of a schedule's phases by kind (move down/up, hold, creep, file or sine path, release)
STEP_COLORS = {"down": "#fde0c5", "up": "#f5e6f7", "hold": "#d6e6f5", "force": "#fff4c2",
               "path": "#e8e8e8", "release": "#e2f0d9"}
STEP_LABELS = {"down": "down", "up": "up", "force": "creep"}


def _save(fig: Figure, path: Path | str) -> Path:
    path = Path(path)
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format="png", dpi=150, bbox_inches="tight")
    return path


def _new(figsize: tuple[float, float]) -> Figure:
    import matplotlib as mpl

    with mpl.rc_context(_STYLE):
        fig = Figure(figsize=figsize, layout="constrained")
    return fig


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


def plot_force(path: Path | str, time: np.ndarray, force: np.ndarray, push_time: float,
               hold_time: float,
               experiment: tuple[np.ndarray | None, np.ndarray | None] | None = None,
               extra: Sequence[tuple[str, np.ndarray, np.ndarray]] = (),
               title: str = "Plate force") -> Path:
    """Plate force vs time: simulation (line), experiment (dots), phases shaded.

    Two panels: the whole run, and a zoom on the push and the start of holding (the push is
    short against the run, yet it holds the peak and the fast layers' response).

    Parameters
    ----------
    time, force : simulated force, s and N, shape (N,).
    push_time, hold_time : t_p and t_h, s (for the shaded phases).
    experiment : (time, force) measured, s and N (optional; either may be None).
    extra : further (label, time, force) curves, e.g. the analytic Eqs. 31-32 force.
    """
    exp_time, exp_force = experiment if experiment is not None else (None, None)
    fig = _new((7.2, 3.4))
    axes = fig.subplots(1, 2, width_ratios=[2, 1], sharey=True)
    end = float(max(time[-1], exp_time[-1] if exp_time is not None else 0.0))
    zoom = min(end, push_time + max(push_time, min(hold_time, 3 * push_time)))
    for ax, xmax in zip(axes, (end, zoom), strict=True):
        ax.set_xlim(0, xmax)
        if exp_time is not None and exp_force is not None:
            sel = exp_time <= xmax
            step = max(1, int(sel.sum()) // 1200)  # a readable cloud, not a solid band
            ax.plot(exp_time[sel][::step], exp_force[sel][::step], ".", ms=2.0, color="0.35",
                    label="experiment", zorder=2)
        ax.plot(time, force, "-", lw=1.5, color="#c0392b", label="FE simulation", zorder=3)
        for (label, t, f), color in zip(extra, ("#2471a3", "#7d3c98", "#117a65"), strict=False):
            ax.plot(t, f, "--", lw=1.2, color=color, label=label, zorder=3)
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.grid(alpha=0.3, lw=0.5)
        ax.set_xlabel("time t (s)")
        _shade_phases(ax, push_time, hold_time, end)
    axes[0].set_ylabel("plate force F (N)")
    axes[0].set_title(title)
    axes[1].set_title("push and early hold", fontsize=9)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=len(labels), frameon=False)
    return _save(fig, path)


def plot_shapes(path: Path | str, triangles: np.ndarray, initial: np.ndarray, held: np.ndarray,
                final: np.ndarray, markers: dict[str, np.ndarray] | None = None,
                simulated: dict[str, np.ndarray] | None = None,
                title: str = "Initial, held and final shapes") -> Path:
    """Outlines of the initial, held and final shapes, with measured and simulated markers.

    Parameters
    ----------
    triangles : (n_tri, 3) node indices.
    initial, held, final : (n_nodes, 2) node positions, m.
    markers : optional {'initial', 'held', 'final'} → (M, 2) measured marker positions, m.
    simulated : optional {'held', 'final'} → (M, 2) simulated positions of the same markers
        (the FE displacement interpolated at the measured initial positions), m; drawn as
        filled dots inside the measured (hollow) symbols, so a miss shows as a gap.
    """
    fig = _new((6.4, 3.6))
    ax = fig.add_subplot()
    edges = boundary_edges(triangles)
    styles = [("initial", initial, "0.55", ":"), ("held (end of holding)", held, "#2471a3", "-"),
              ("final", final, "#c0392b", "-")]
    for label, pos, color, ls in styles:
        seg = pos[edges] * _MM
        ax.add_collection(LineCollection(seg, colors=color, linestyles=ls, lw=1.4, label=label))
    if markers is not None:
        kinds = [("initial", "o", "0.45"), ("held", "s", "#2471a3"), ("final", "^", "#c0392b")]
        for key, marker, color in kinds:
            p = markers[key] * _MM
            ax.plot(p[:, 0], p[:, 1], marker, ms=4.0, mfc="none", mec=color, mew=0.9, ls="none",
                    label=f"measured markers, {key}")
    if simulated is not None:
        for key, color in (("held", "#2471a3"), ("final", "#c0392b")):
            p = simulated[key] * _MM
            ax.plot(p[:, 0], p[:, 1], "o", ms=1.8, color=color, ls="none",
                    label=f"simulated markers, {key}")
    lo = np.min([initial.min(0), held.min(0), final.min(0)], axis=0) * _MM
    hi = np.max([initial.max(0), held.max(0), final.max(0)], axis=0) * _MM
    pad = 0.04 * (hi - lo).max()
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_title(title)
    fig.legend(loc="outside lower center", ncols=3 if simulated is None else 4, frameon=False,
               fontsize=8)
    return _save(fig, path)


def plot_mesh(path: Path | str, nodes: np.ndarray, triangles: np.ndarray,
              plate: tuple[float, float] | None = None, title: str | None = None) -> Path:
    """The triangle mesh (mm), with the plate's extent on the top surface when given.

    Parameters
    ----------
    nodes : (n_nodes, 2) m. triangles : (n_tri, 3).
    plate : (x_min, x_max) of the plate, m.
    """
    fig = _new((6.4, 2.8))
    ax = fig.add_subplot()
    p = nodes * _MM
    ax.triplot(p[:, 0], p[:, 1], triangles, color="0.3", lw=0.5)
    if plate is not None:
        top = p[:, 1].max()
        ax.plot(np.array(plate) * _MM, [top, top], color="#c0392b", lw=4, solid_capstyle="butt",
                label="plate")
        ax.legend(loc="upper right", frameon=False, bbox_to_anchor=(1.0, 1.18))
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_title(title or f"Mesh: {len(nodes)} nodes, {len(triangles)} triangles")
    return _save(fig, path)


def plot_schedule(path: Path | str, time: np.ndarray, force: np.ndarray,
                  position: np.ndarray | None, phases: Sequence[tuple[str, str, float, float]],
                  experiment: tuple[np.ndarray | None, ...] | None = None,
                  title: str = "Plate force and position") -> Path:
    """A schedule's plate force (top) and plate position (bottom) vs time, steps shaded.

    Parameters
    ----------
    time, force : simulated force, s and N; position : plate displacement, m (positive down;
        NaN once the plate is taken away), or None.
    phases : (name, shading kind: a key of ``STEP_COLORS``, start s, end s) per phase.
    experiment : (time s, force N, distance m or None), measured (optional).
    """
    exp = tuple(experiment) + (None,) * (3 - len(experiment)) if experiment else (None,) * 3
    fig = _new((7.2, 4.6))
    ax_f, ax_d = fig.subplots(2, 1, sharex=True, height_ratios=[3, 2])
    if exp[0] is not None and exp[1] is not None:
        step = max(1, exp[0].size // 1500)
        ax_f.plot(exp[0][::step], exp[1][::step], ".", ms=2.0, color="0.35", label="experiment")
        if exp[2] is not None:
            ax_d.plot(exp[0][::step], _MM * exp[2][::step], ".", ms=2.0, color="0.35")
    ax_f.plot(time, force, "-", lw=1.4, color="#c0392b", label="FE simulation")
    if position is not None:
        ax_d.plot(time, _MM * position, "-", lw=1.4, color="#2471a3")
    end = float(max(time[-1], exp[0][-1] if exp[0] is not None else 0.0))
    ax_f.set_xlim(0, end)
    for ax in (ax_f, ax_d):
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.grid(alpha=0.3, lw=0.5)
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
    ax_d.set_ylabel("plate position (mm, down)")
    ax_d.set_xlabel("time t (s)")
    ax_f.set_title(title, pad=16)
    handles, labels = ax_f.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=len(labels), frameon=False)
    return _save(fig, path)
