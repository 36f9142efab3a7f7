"""Marker positions of one push-hold-release experiment and their interpolation on the mesh.

Markers are points painted on the body and tracked by a camera in the initial, held (end of
holding) and final (after release) shapes (paper §III-A, Fig. 5). A marker need not sit on a
node: it is located by its initial position and its displacement is interpolated from nodal
displacements with the linear shape functions of the element that contains it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse

from rheosim.errors import DataError, MeshError
from rheosim.fe.mesh import TriMesh, locate_points


def _positions(values, name: str) -> np.ndarray:
    a = np.asarray(values, dtype=float)
    if a.ndim != 2 or a.shape[1] != 2 or a.shape[0] < 1:
        raise DataError(
            f"{name} marker positions must have shape (m, 2) with m >= 1, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise DataError(f"{name} marker positions must be finite (found NaN or inf)")
    return a


@dataclass(frozen=True)
class MarkerData:
    """Measured marker positions in m, each (m, 2) in the same marker order.

    Parameters
    ----------
    initial : positions before pushing.
    held : positions at the end of holding (t = t_p + t_h), plate still down.
    final : positions after release.
    final_time : time after release (s) at which ``final`` was measured; None = recovery complete.
    """

    initial: np.ndarray
    held: np.ndarray
    final: np.ndarray
    final_time: float | None = None

    def __post_init__(self) -> None:
        ini = _positions(self.initial, "initial")
        held = _positions(self.held, "held")
        fin = _positions(self.final, "final")
        if held.shape != ini.shape or fin.shape != ini.shape:
            raise DataError(
                "initial, held and final marker arrays must have the same shape, got "
                f"{ini.shape}, {held.shape}, {fin.shape}"
            )
        if self.final_time is not None:
            ft = float(self.final_time)
            if not np.isfinite(ft) or ft < 0.0:
                raise DataError(f"final_time must be >= 0 s after release (or None), got {ft!r}")
            object.__setattr__(self, "final_time", ft)
        object.__setattr__(self, "initial", ini)
        object.__setattr__(self, "held", held)
        object.__setattr__(self, "final", fin)

    @property
    def n(self) -> int:
        """Number of markers."""
        return int(self.initial.shape[0])


def marker_operator(mesh: TriMesh, points: np.ndarray) -> sparse.csr_matrix:
    """Sparse interpolation matrix W (m, n_nodes): marker values = W @ nodal values.

    Each row holds the barycentric weights of the marker in its element (linear shape functions),
    so W @ u for nodal displacements u (n_nodes, 2) gives the markers' displacements (m, 2).

    Raises
    ------
    DataError naming the first marker (index and position) outside the body.
    """
    pts = _positions(points, "initial")
    try:
        elem, bary = locate_points(mesh, pts)
    except MeshError as exc:
        raise DataError(f"marker outside the body: {exc}") from exc
    rows = np.repeat(np.arange(len(pts)), 3)
    cols = mesh.triangles[elem].ravel()
    return sparse.csr_matrix((bary.ravel(), (rows, cols)), shape=(len(pts), mesh.n_nodes))


def marker_displacements(mesh: TriMesh, displacement: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Displacements (m, 2) in m of markers at initial ``points`` from nodal ``displacement``."""
    u = np.asarray(displacement, dtype=float)
    if u.shape != (mesh.n_nodes, 2):
        raise DataError(f"displacement must have shape ({mesh.n_nodes}, 2), got {u.shape}")
    return marker_operator(mesh, points) @ u


def rms_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Root-mean-square Euclidean distance between two (m, 2) position sets, m."""
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1))))
