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

from rheosim.errors import DataError, MarkerOutsideError, MeshError
from rheosim.fe.boundary import nearest_boundary_points
from rheosim.fe.mesh import TriMesh, locate_points, locate_points_or_none

#: Data-derived projection tolerance: this many times the estimated marker noise σ̂ (per
#: coordinate). The outside distance of a boundary marker is |normal noise| ~ |N(0, σ)|, which
#: exceeds 5σ with probability 6e-7.
TOLERANCE_NOISE_FACTOR = 5.0
#: A projection farther than this many σ̂ is reported as a warning (P(|N(0,1)| > 3) = 0.3 %).
WARN_NOISE_FACTOR = 3.0
#: Before the noise is known (reading the data): markers farther outside than this fraction of
#: the body's smaller side are refused at once (a unit or coordinate mistake, not noise).
GROSS_FRACTION = 0.05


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


@dataclass(frozen=True)
class MarkerProjection:
    """Initial marker positions as used by the fits: outside markers moved onto the outline.

    ``points`` (m, 2) in m: the measured initial positions, except that a position outside the
    body is replaced by the nearest point of the body's boundary (the marker was painted on the
    outline and photographed with noise); ``distance`` (m,) in m: how far each measured position
    lay outside (0 inside). The measured held and final displacements are kept as measured.
    """

    points: np.ndarray
    distance: np.ndarray

    @property
    def n_projected(self) -> int:
        """Number of markers that were outside and projected."""
        return int(np.count_nonzero(self.distance > 0.0))

    @property
    def max_distance(self) -> float:
        """Largest projection distance, m (0 when none was outside)."""
        return float(self.distance.max()) if self.distance.size else 0.0

    def check(self, tolerance: float, source: str) -> None:
        """Raise MarkerOutsideError for the farthest marker if it lies beyond ``tolerance`` (m).

        ``source`` says where the tolerance came from (for the message's remedy).
        """
        if self.distance.size == 0 or self.max_distance <= tolerance:
            return
        k = int(np.argmax(self.distance))
        n_far = int(np.count_nonzero(self.distance > tolerance))
        more = f" ({n_far} markers are beyond it)" if n_far > 1 else ""
        raise MarkerOutsideError(
            f"marker {k + 1} lies {self.distance[k]:.3g} m outside the body, beyond the "
            f"projection tolerance {tolerance:.3g} m ({source}){more}; check its position and "
            "units, or set experiment.marker_tolerance (m)", k, self.distance[k], tolerance)


def project_markers(mesh: TriMesh, initial: np.ndarray) -> MarkerProjection:
    """Move markers outside the body onto its nearest boundary point (see MarkerProjection)."""
    pts = _positions(initial, "initial")
    elem, _ = locate_points_or_none(mesh, pts)
    out = np.flatnonzero(elem < 0)
    points, dist = pts.copy(), np.zeros(len(pts))
    if out.size:
        near, d = nearest_boundary_points(mesh, pts[out])
        points[out], dist[out] = near, np.maximum(d, np.finfo(float).tiny)
    return MarkerProjection(points, dist)


def marker_noise(residuals: np.ndarray) -> float:
    """Marker noise σ̂ (m, per coordinate of one photographed position) from held residuals.

    A held-shape residual r = (held − initial) − model holds the noise of two photographed
    positions, Var r = 2σ² per coordinate; σ̂ = 1.4826·MAD(r)/√2 (the median absolute deviation
    ignores a few gross markers, which would inflate an RMS estimate and hence the tolerance).
    """
    r = np.asarray(residuals, dtype=float).ravel()
    if r.size == 0:
        return 0.0
    return float(1.4826 * np.median(np.abs(r - np.median(r))) / np.sqrt(2.0))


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
    """Displacements (m, 2) in m of markers at initial ``points`` from nodal ``displacement``.

    A point outside the body is taken at its nearest boundary point (:func:`project_markers`).
    """
    u = np.asarray(displacement, dtype=float)
    if u.shape != (mesh.n_nodes, 2):
        raise DataError(f"displacement must have shape ({mesh.n_nodes}, 2), got {u.shape}")
    return marker_operator(mesh, project_markers(mesh, points).points) @ u


def rms_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Root-mean-square Euclidean distance between two (m, 2) position sets, m."""
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1))))
