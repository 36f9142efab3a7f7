"""Grid lines of structured meshes and the plate's contact edges (plain arrays, no mesh type).

Lengths in m. Used by rheosim.fe.mesh (rectangle_mesh, node_sets), re-exported there.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from rheosim.errors import MeshError, PlateEdgeError

#: a plate edge may miss the nearest top node by this fraction of the local top-edge length
EDGE_TOL = 1e-3


def plate_edges(plate_width: float, plate_center: float) -> tuple[float, float]:
    """x of the plate's left and right edges in m (pass them as ``x_breaks``)."""
    return plate_center - plate_width / 2, plate_center + plate_width / 2


def grid_lines(width: float, nx: int, x_breaks: Sequence[float] = ()) -> np.ndarray:
    """x of the nx + 1 vertical grid lines of :func:`rectangle_mesh`, shape (nx+1,), m.

    The breaks strictly inside (0, width) split [0, width] into segments; each gets at least
    one column and the nx columns are shared by the smallest-divisor (Adams) rule: repeatedly
    give a column to the segment with the largest cells. That minimises the largest cell width,
    gives every segment a whole number of equal cells, and reproduces the uniform grid exactly
    whenever the breaks already lie on it (then the plain uniform grid is returned, bit for bit).
    Ties go to the leftmost segment, so mirror-symmetric breaks give a mirror-symmetric grid
    whenever the rule's counts are symmetric (e.g. 4, 3, 4), not always (10 columns: 4, 3, 3).

    Parameters
    ----------
    width : body width in m; nx : number of columns (>= 1); x_breaks : x in m that must be
        grid lines (values at 0 and width, and duplicates within 1e-9·width, are dropped).

    Raises
    ------
    MeshError for a break outside [0, width] or fewer columns than segments.
    """
    x_uniform = np.linspace(0.0, width, nx + 1)
    b = np.asarray(x_breaks, dtype=float).ravel()
    tol = 1e-9 * width  # breaks this close to each other, an end or a grid line are that one
    if b.size and (not np.all(np.isfinite(b)) or b.min() < -tol or b.max() > width + tol):
        raise MeshError(f"x_breaks must lie in [0, {width:.6g}] m (the body), got {b.tolist()}")
    b = np.unique(b[(b > tol) & (b < width - tol)])
    b = b[np.insert(np.diff(b) > tol, 0, True)] if b.size else b
    if b.size == 0 or np.abs(x_uniform[:, None] - b[None, :]).min(axis=0).max() <= tol:
        return x_uniform
    ends = np.concatenate([[0.0], b, [width]])
    length = np.diff(ends)
    if nx < length.size:
        raise MeshError(
            f"nx = {nx} columns cannot give each of the {length.size} segments between the "
            f"x_breaks {b.tolist()} m a cell; expected nx >= {length.size}"
        )
    cells = np.ones(length.size, dtype=np.int64)
    for _ in range(nx - length.size):
        cells[np.argmax(length / cells)] += 1
    parts = [np.linspace(ends[k], ends[k + 1], cells[k] + 1)[:-1] for k in range(length.size)]
    return np.append(np.concatenate(parts), width)


def contact_edges(
    x_top: np.ndarray, lo: float, hi: float, tol: float, x_inside: np.ndarray
) -> tuple[tuple[float, float], tuple[float, float]]:
    """The plate's contact edges on the top surface and their tolerances, m.

    Parameters
    ----------
    x_top : sorted distinct x of the top-surface nodes, shape (k,);
    lo, hi : plate edges (:func:`plate_edges`); tol : geometric tolerance of the mesh;
    x_inside : x of the top nodes within [lo − tol, hi + tol] (for the message).

    Returns
    -------
    (left, right) contact edges (the plate edges, clipped to the top surface: a plate wider
    than the body ends where the body does) and (tol_left, tol_right) = max(tol, EDGE_TOL × the
    top-edge length next to the node nearest each edge).

    Raises
    ------
    MeshError naming the plate edges, the contact span the nodes would give and the remedy
    when an edge has no top node within its tolerance (the contact would silently end at the
    last node inside the plate).
    """
    edges = (max(lo, float(x_top[0])), min(hi, float(x_top[-1])))
    missed, etol = [], []
    for e in edges:
        k = int(np.argmin(np.abs(x_top - e)))
        near = x_top[max(k - 1, 0) : k + 2]
        local = float(np.diff(near).min()) if near.size > 1 else float(np.ptp(x_top))
        etol.append(max(tol, EDGE_TOL * local))
        if abs(x_top[k] - e) > etol[-1]:
            missed.append(e)
    if missed:
        narrower = 1.0 - float(np.ptp(x_inside)) / (edges[1] - edges[0])
        where = " and ".join(f"{e:.6g}" for e in missed)
        fact = (f"the plate edges x = {lo:.6g} m and {hi:.6g} m miss the mesh nodes: the top "
                f"nodes under the plate span only x = {x_inside.min():.6g}.."
                f"{x_inside.max():.6g} m ({narrower:.1%} narrower contact); put top-surface "
                f"nodes at x = {where} m")
        raise PlateEdgeError(f"{fact}, or for a rectangle mesh pass the plate edges as x_breaks "
                             "to align the grid", fact)
    return edges, (etol[0], etol[1])
