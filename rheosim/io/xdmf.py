"""Fields for ParaView: an XDMF 3 time series (``fields.xdmf`` + ``fields.h5``) of a run.

Written by :class:`FieldWriter`, a listener on the solver's output events: ``writer(j, u)`` is
the displacement sink of :func:`rheosim.fe.solver.simulate` (``simulate --fields``), and
``export`` feeds it the frames of a results file in the same way, so there is one path.

Layout of ``fields.h5`` (float64, SI; one dataset per output time j, zero-padded)::

    /mesh/points        (n_nodes, 3) m   initial node positions (z = 0: the r–z or x–y section)
    /mesh/triangles     (n_tri, 3)       node indices
    /displacement/J     (n_nodes, 3) m   node displacement (u_z = 0)               point data
    /strain/J           (n_tri, 9)   1   strain tensor, row-major 3 × 3 (plane strain) cell data
    /stress/J           (n_tri, 9)   Pa  total stress tensor                         cell data
    /stress_<branch>/J  (n_tri, 9)   Pa  stress of each branch (branch1.., dashpot, spring)

A finite-strain run's fields (:class:`FiniteFieldWriter`) are the large-strain ones instead:
``deformation_gradient`` F, ``volume_ratio`` J (n_tri,), ``strain`` the Hencky strain ln V,
``stress`` and ``stress_<part>`` Cauchy stresses, ``elastic_b_branch<i>`` each branch's b_e
(:mod:`rheosim.physics.finite_fields`).

``fields.xdmf`` has one temporal collection; each time step's grid includes the shared mesh
(``xi:include``), ``<Time Value=…>`` in s, and the attributes above (displacement a Vector,
the rest Tensors). How strain and stress are computed: :mod:`rheosim.fe.fields`.
"""

from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import quoteattr

import h5py
import numpy as np

from rheosim.errors import ModelError
from rheosim.fe.fields import (
    RegionStresses,
    StressIntegrator,
    element_strain,
    strain_operator,
    strain_tensor,
    voigt_of,
)
from rheosim.physics.models import ParallelModel

XDMF_NAME, H5_NAME = "fields.xdmf", "fields.h5"
UNITS = {"displacement": "m", "strain": "1", "stress": "Pa"}


def _frame(j: int) -> str:
    return f"{j:06d}"


class FieldWriter:
    """Displacement and strain at every output event, stress at :meth:`finish`.

    Parameters
    ----------
    h5_path : the HDF5 file to write (a temporary of the output folder).
    nodes : initial node positions in m, (n_nodes, 2); triangles : (n_tri, 3).
    section : the body's section (rheosim.fe.assembly.Section; default plane strain) and
    poisson : its Poisson's ratio (the out-of-plane strain of a plane-stress section).
    Axisymmetric results are the r–z half-section (x the radius).
    """

    def __init__(self, h5_path: Path | str, nodes: np.ndarray, triangles: np.ndarray,
                 section=None, poisson: float | None = None) -> None:
        self.section, self.poisson = section, poisson
        self.f = h5py.File(h5_path, "w")
        self.n_nodes, self.n_tri = len(nodes), len(triangles)
        points = np.zeros((self.n_nodes, 3))
        points[:, :2] = nodes
        self._put("mesh/points", points, "m")
        self._put("mesh/triangles", np.asarray(triangles, np.int64), "1")
        self.op = strain_operator(nodes, triangles, section)
        self.frames = 0
        self.fields: list[tuple[str, str, str]] = [("displacement", "Vector", "Node"),
                                                   ("strain", "Tensor", "Cell")]

    def _put(self, name: str, data: np.ndarray, units: str) -> None:
        _put(self.f, name, data, units)

    def __call__(self, j: int, u: np.ndarray) -> None:
        """The j-th stored displacement u in m, (n_nodes, 2) (the solver's sink signature)."""
        u3 = np.zeros((self.n_nodes, 3))
        u3[:, :2] = np.asarray(u, float).reshape(-1, 2)
        self._put(f"displacement/{_frame(j)}", u3, "m")
        strain = element_strain(self.op, u)
        self._put(f"strain/{_frame(j)}", strain_tensor(strain, self.section,
                                                      self.poisson).reshape(-1, 9), "1")
        self.frames = max(self.frames, j + 1)

    def finish(self, times: np.ndarray, model: ParallelModel | None, poisson: float,
               switch_at=None, regions: tuple = ()) -> None:
        """Stresses of every frame (from the stored strains, in time order), then close.

        ``times``: the output times in s, one per frame; ``switch_at(t)`` → True where the
        unloading viscosities hold (dual moduli); ``model`` None: no stresses; ``regions``:
        (elements, model, poisson) of every material of a body with regions (then ``model`` and
        ``poisson`` are unused: :class:`rheosim.fe.fields.RegionStresses`).
        """
        times = np.asarray(times, float)
        if times.size != self.frames:
            raise ValueError(f"{times.size} output times for {self.frames} frames")
        if model is not None:
            integ = (RegionStresses(regions, self.n_tri, self.section) if regions
                     else StressIntegrator(model, poisson, self.n_tri, self.section))
            names = None
            for j, t in enumerate(times):
                voigt = self._voigt(j)
                stresses = integ.step(float(t), voigt, bool(switch_at(t)) if switch_at else False)
                for key, s in stresses.items():
                    name = "stress" if key == "total" else f"stress_{key}"
                    self._put(f"{name}/{_frame(j)}", s.reshape(-1, 9), "Pa")
                names = list(stresses)
            self.fields += [("stress" if k == "total" else f"stress_{k}", "Tensor", "Cell")
                            for k in (["total"] + [k for k in names if k != "total"])]
        self.f.attrs["time"] = times
        self.times = times
        self.f.close()

    def _voigt(self, j: int) -> np.ndarray:
        return voigt_of(np.asarray(self.f[f"strain/{_frame(j)}"]).reshape(-1, 3, 3),
                        self.section)

    def close(self) -> None:
        """Close the HDF5 file (after a failure; :meth:`finish` closes it otherwise)."""
        if self.f.id.valid:
            self.f.close()

    def xdmf(self, h5_name: str = H5_NAME) -> str:
        """The XDMF 3 text of the finished series (``h5_name``: the HDF5 file's name beside it)."""
        return xdmf_text(self.n_nodes, self.n_tri, self.times, self.fields, h5_name)


class FiniteFieldWriter:
    """The fields of a finite-strain run (rheosim.fe.finite.fields), written as they come.

    ``writer(j, t, u, s, rate, law)`` takes the j-th stored output: time t in s, displacement
    u in m (n_dof,), internal variables s (n_el, S), the dashpot's strain rate (n_el, 4) in
    1/s or None, and the law in force (rheosim.physics.finite_strain.FiniteLaw) — the
    engine's output event (``simulate --fields``) or a results file's stored state
    (``export``), one path. Layout as the module docstring's, with the finite-strain fields:
    ``deformation_gradient`` F, ``volume_ratio`` J (a scalar), ``strain`` the Hencky strain
    ln V, ``stress`` the Cauchy stress and each part's, ``elastic_b_branch<i>`` each branch's
    b_e — spatial tensors, shown on the deformed mesh (ParaView: Warp By Vector with the
    displacement).
    """

    def __init__(self, h5_path: Path | str, nodes: np.ndarray, triangles: np.ndarray,
                 kinematics) -> None:
        self.f = h5py.File(h5_path, "w")
        self.kin = kinematics
        self.n_nodes, self.n_tri = len(nodes), len(triangles)
        points = np.zeros((self.n_nodes, 3))
        points[:, :2] = nodes
        _put(self.f, "mesh/points", points, "m")
        _put(self.f, "mesh/triangles", np.asarray(triangles, np.int64), "1")
        self.fields: list[tuple[str, str, str]] = [("displacement", "Vector", "Node")]
        self.times: list[float] = []

    def __call__(self, j: int, t: float, u: np.ndarray, s: np.ndarray,
                 rate: np.ndarray | None, law) -> None:
        from rheosim.fe.finite.fields import element_fields

        if j != len(self.times):
            raise ValueError(f"output {j} after {len(self.times)} outputs: expected them in order")
        u = np.asarray(u, float).reshape(-1, 2)
        u3 = np.zeros((self.n_nodes, 3))
        u3[:, :2] = u
        _put(self.f, f"displacement/{_frame(j)}", u3, "m")
        fields = element_fields(self.kin, law, u.reshape(-1), s, rate)
        for name, value in fields.items():
            scalar = value.ndim == 1
            _put(self.f, f"{name}/{_frame(j)}", value if scalar else value.reshape(-1, 9),
                 FINITE_UNITS.get(name, "Pa" if name.startswith("stress") else "1"))
            if j == 0:
                self.fields.append((name, "Scalar" if scalar else "Tensor", "Cell"))
        self.times.append(float(t))

    def finish(self) -> None:
        """Store the output times and close the file."""
        self.times = np.asarray(self.times, float)
        self.f.attrs["time"] = self.times
        self.f.close()

    def close(self) -> None:
        """Close the HDF5 file (after a failure; :meth:`finish` closes it otherwise)."""
        if self.f.id.valid:
            self.f.close()

    def xdmf(self, h5_name: str = H5_NAME) -> str:
        """The XDMF 3 text of the finished series."""
        return xdmf_text(self.n_nodes, self.n_tri, self.times, self.fields, h5_name)


#: units of the finite-strain fields that are not stresses (Pa)
FINITE_UNITS = {"deformation_gradient": "1", "volume_ratio": "1", "strain": "1"}


def _put(f: h5py.File, name: str, data: np.ndarray, units: str) -> None:
    """One field dataset; an infinite value is refused (ModelError): no state of a run gives
    one, so it is an overflow from a damaged input, and ParaView would show it as data (NaN
    stays: a branch's field on the elements of a region without that branch)."""
    data = np.asarray(data)
    if np.issubdtype(data.dtype, np.floating) and np.isinf(data).any():
        raise ModelError(f"the field {name} overflows to infinity")
    ds = f.create_dataset(name, data=data)
    ds.attrs["units"] = units


def xdmf_text(n: int, m: int, times, fields: list[tuple[str, str, str]],
              h5_name: str = H5_NAME) -> str:
    """XDMF 3 of a time series on one triangle mesh of n nodes and m triangles: ``fields``
    (name, Vector | Tensor | Scalar, Node | Cell) stored as ``name/<frame>`` in ``h5_name``."""

    def item(path: str, dims: str, kind: str = "Float") -> str:
        return (f'<DataItem DataType="{kind}" Dimensions="{dims}" Format="HDF" '
                f'Precision="8">{h5_name}:/{path}</DataItem>')

    lines = ['<?xml version="1.0"?>',
             '<Xdmf Version="3.0" xmlns:xi="http://www.w3.org/2001/XInclude">',
             "<Domain>",
             '<Grid Name="mesh" GridType="Uniform">',
             f'<Geometry GeometryType="XYZ">{item("mesh/points", f"{n} 3")}</Geometry>',
             f'<Topology TopologyType="Triangle" NumberOfElements="{m}">'
             f'{item("mesh/triangles", f"{m} 3", "Int")}</Topology>',
             "</Grid>",
             '<Grid Name="TimeSeries" GridType="Collection" CollectionType="Temporal">']
    include = ('<xi:include xpointer="xpointer(//Grid[@Name=&quot;mesh&quot;]/*'
               '[self::Topology or self::Geometry])"/>')
    width = {"Vector": " 3", "Tensor": " 9", "Scalar": ""}
    for j, t in enumerate(times):
        lines += [f'<Grid Name="step{_frame(j)}" GridType="Uniform">', include,
                  f'<Time Value="{float(t)!r}"/>']
        for name, kind, center in fields:
            dims = f"{n if center == 'Node' else m}{width[kind]}"
            lines.append(f"<Attribute Name={quoteattr(name)} AttributeType=\"{kind}\" "
                         f'Center="{center}">{item(f"{name}/{_frame(j)}", dims)}</Attribute>')
        lines.append("</Grid>")
    lines += ["</Grid>", "</Domain>", "</Xdmf>", ""]
    return "\n".join(lines)


def write_curves(path: Path | str, columns: dict[str, np.ndarray]) -> None:
    """A CSV of curves: header ``name_unit`` columns (e.g. ``time_s``), full precision (%.17g);
    NaN written as empty fields (e.g. the plate position once the plate is taken away)."""
    names = list(columns)
    data = np.column_stack([np.asarray(columns[k], float) for k in names])
    with open(path, "w", encoding="utf-8") as handle:
        handle.write(",".join(names) + "\n")
        for row in data:
            handle.write(",".join("" if not np.isfinite(v) else f"{v:.17g}" for v in row) + "\n")
