"""Mesh files: Gmsh .msh through meshio (optional dependency) and rheosim's own HDF5 mesh.

rheosim's HDF5 mesh: datasets ``/mesh/nodes`` (n_nodes, 2) float64 in m and ``/mesh/triangles``
(n_el, 3) int64, counter-clockwise (the same layout the results file uses for its mesh).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import h5py
import numpy as np

from rheosim.errors import MeshError
from rheosim.fe.mesh import TriMesh, _signed_areas

MESHIO_HINT = "install it with pip install 'rheosim[gmsh]' or pip install meshio"


def read_mesh(path: str | os.PathLike) -> TriMesh:
    """Read a 2D triangle mesh from ``.msh`` (Gmsh, via meshio) or ``.h5`` (rheosim).

    For .msh files only linear triangle cells are kept, nodes no triangle uses are dropped, and
    x, y are used (z must be constant). A mesh whose triangles are all clockwise (a surface
    oriented towards −z) is flipped to counter-clockwise; mixed orientations are an error.

    Raises
    ------
    MeshError : missing file, unknown suffix, meshio not installed, no triangles, bad datasets.
    """
    path = Path(path)
    from rheosim.paths import check_regular

    check_regular(path, MeshError, "mesh")
    suffix = path.suffix.lower()
    if suffix == ".msh":
        return _read_msh(path)
    if suffix in (".h5", ".hdf5"):
        return _read_h5(path)
    raise MeshError(f"unknown mesh file type {path.suffix!r} ({path}); expected .msh or .h5")


def _read_msh(path: Path) -> TriMesh:
    try:
        import meshio
    except ImportError as exc:
        raise MeshError(f"reading Gmsh file {path} needs meshio: {MESHIO_HINT}") from exc
    try:
        m = meshio.gmsh.read(str(path))  # meshio.read prints and exits on a bad file
        blocks = [np.asarray(c.data) for c in m.cells if c.type == "triangle"]
        types = sorted({c.type for c in m.cells})
        tris = np.vstack(blocks).astype(np.int64) if blocks else None
        pts = np.asarray(m.points, dtype=float)
    except (Exception, SystemExit) as exc:  # meshio raises many types for malformed files
        what = type(exc).__name__ if not str(exc) else str(exc).splitlines()[0][:80]
        raise MeshError(f"{path}: not a readable Gmsh mesh ({what}); expected a Gmsh .msh file "
                        "(format 2.2 or 4.1) with triangle cells") from None
    if tris is None:
        raise MeshError(f"{path} has no linear triangle cells (found {types}); expected triangles")
    if pts.ndim != 2 or pts.shape[1] < 2 or tris.size == 0 or tris.min() < 0 \
            or tris.max() >= len(pts):
        raise MeshError(f"{path}: the triangles refer to nodes the file does not have; expected "
                        "a complete Gmsh mesh")
    if pts.shape[1] > 2 and np.ptp(pts[np.unique(tris), 2]) > 1e-12 * max(np.ptp(pts), 1e-300):
        raise MeshError(f"{path} is not a planar mesh in the x-y plane (z varies)")
    return _compact(pts[:, :2], tris)


def read_physical_groups(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """The 2D physical groups of a Gmsh ``.msh`` file: name → indices of its triangles in the
    order :func:`read_mesh` numbers them (its triangle cells in file order).

    Raises
    ------
    MeshError : not a readable Gmsh mesh, or meshio not installed.
    """
    path = Path(path)
    try:
        import meshio
    except ImportError as exc:
        raise MeshError(f"reading Gmsh file {path} needs meshio: {MESHIO_HINT}") from exc
    try:
        m = meshio.gmsh.read(str(path))
        tags = m.cell_data.get("gmsh:physical")
        names = {int(v[0]): str(k) for k, v in m.field_data.items() if int(v[1]) == 2}
        blocks = [np.asarray(tags[i]).ravel() if tags is not None else
                  np.full(len(c.data), -1) for i, c in enumerate(m.cells) if c.type == "triangle"]
    except (Exception, SystemExit) as exc:
        what = type(exc).__name__ if not str(exc) else str(exc).splitlines()[0][:80]
        raise MeshError(f"{path}: not a readable Gmsh mesh ({what})") from None
    tag = np.concatenate(blocks) if blocks else np.zeros(0, np.int64)
    return {name: np.flatnonzero(tag == k) for k, name in names.items()}


def _compact(nodes: np.ndarray, tris: np.ndarray) -> TriMesh:
    """Drop unused nodes, renumber, orient counter-clockwise if all triangles are clockwise."""
    used, inverse = np.unique(tris, return_inverse=True)
    tris = inverse.reshape(tris.shape)
    nodes = nodes[used]
    area = _signed_areas(nodes, tris)
    if np.all(area < 0):
        tris = tris[:, [0, 2, 1]]
    return TriMesh(nodes, tris)


def _read_h5(path: Path) -> TriMesh:
    try:
        with h5py.File(path, "r") as f:
            for name in ("mesh/nodes", "mesh/triangles"):
                if name not in f:
                    raise MeshError(f"{path} has no dataset /{name}; expected a rheosim mesh file")
            nodes = _dataset(f, path, "mesh/nodes", np.floating)
            tris = _dataset(f, path, "mesh/triangles", np.integer)
    except OSError as exc:
        what = str(exc).splitlines()[0][:80] if str(exc) else type(exc).__name__
        raise MeshError(f"{path}: not a readable HDF5 mesh ({what}); expected a rheosim mesh "
                        "file") from None
    if nodes.ndim != 2 or nodes.shape[1] != 2 or tris.ndim != 2 or tris.shape[1] != 3:
        raise MeshError(f"{path}: /mesh/nodes has shape {nodes.shape} and /mesh/triangles "
                        f"{tris.shape}; expected (n_nodes, 2) and (n_triangles, 3)")
    if tris.size and (tris.min() < 0 or tris.max() >= len(nodes)):
        raise MeshError(f"{path}: /mesh/triangles refers to nodes outside 0..{len(nodes) - 1}; "
                        "expected node indices of /mesh/nodes")
    if not np.all(np.isfinite(nodes)):
        raise MeshError(f"{path}: /mesh/nodes has values that are not finite numbers")
    return TriMesh(nodes, tris)


def _dataset(f, path: Path, name: str, kind) -> np.ndarray:
    """A numeric dataset of a mesh file (MeshError naming it if it holds text or the like)."""
    d = f[name]
    if not isinstance(d, h5py.Dataset) or not (np.issubdtype(d.dtype, kind)
                                               or np.issubdtype(d.dtype, np.integer)):
        what = d.dtype if isinstance(d, h5py.Dataset) else "a group"
        raise MeshError(f"{path}: /{name} holds {what}; expected "
                        f"{'numbers (m)' if kind is np.floating else 'integer node indices'}")
    return np.asarray(d[...], dtype=float if kind is np.floating else np.int64)


def write_mesh_h5(mesh: TriMesh, path: str | os.PathLike) -> Path:
    """Write rheosim's HDF5 mesh atomically (temporary file in the same folder, then replace).

    Returns the path written.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent or ".")
    os.close(fd)
    try:
        with h5py.File(tmp, "w", libver=("v108", "latest")) as f:  # attributes > 64 kB
            g = f.create_group("mesh")
            # Fletcher-32 checksums: a changed byte is a read error, not another mesh
            d = g.create_dataset("nodes", data=np.asarray(mesh.nodes, dtype=np.float64),
                                 fletcher32=mesh.n_nodes > 0)
            d.attrs["unit"] = "m"
            g.create_dataset("triangles", data=np.asarray(mesh.triangles, dtype=np.int64),
                             fletcher32=len(mesh.triangles) > 0)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path
