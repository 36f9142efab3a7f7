"""HDF5 results files and atomic writing of every output file.

Layout of a results file (float64 everywhere, a ``units`` attribute on every dataset)::

    /                      attrs: rheosim_version, config (the effective config, YAML), config_text
                           (the file as written), config_path, overrides (JSON), experiment_id,
                           effective_config_sha256, provenance (JSON), created (UTC)
    /mesh/nodes            (n_nodes, 2)   m      initial node positions
    /mesh/triangles        (n_tri, 3)     1      node indices (int64)
    /mesh                  attrs: kind (plane-strain | plane-stress | axisymmetric: x is the
                                  radius), thickness (m, plane sections)
    /time                  (n_steps,)     s      time of every stored plate-force sample
    /plate_force           (n_steps,)     N      plate force, positive in compression
    /plate_position        (n_steps,)     m      plate displacement from first touch, positive
                                                  down (NaN once the plate is taken away)
    /contact_width         (n_steps,)     m      length of the top surface touching the plate
    /force_grid/time, /force_grid/plate_force  s, N  the force on a uniform grid (when asked)
    /output_time           (n_out,)       s      times of the stored displacements
    /displacement          (n_out, n_nodes, 2) m displacement of every node at output_time
    /shapes/initial|held|final (n_nodes, 2) m    node positions: before, end of holding, final
    /shapes/steps/<name>   (n_nodes, 2)   m      node positions at the end of every protocol phase
                                                  (attr end_time, s; names step1_move, … or
                                                  push, hold, release)
    /model/E, /model/c, /model/alpha (n,) Pa, Pa·s, Pa·s  attrs: dashpot, dashpot_alpha, spring,
                                                  poisson, density (SI); of the elements
                                                  no region claims when there are regions;
                                                  strain (small | finite), and at finite
                                                  strain stiffening_law, stiffening_w
    /regions/<k>/elements, E, c, alpha              material region k (k = 0, 1, …): its
                           element indices (int64) and model; attrs: name, dashpot,
                           dashpot_alpha, spring, poisson, density (SI)
    /protocol              attrs: kind (push-hold | schedule), plate_width, plate_center, and
                                  for push-hold speed, push_time, hold_time, recovery_time (SI);
                                  phase_names (JSON), phase_kinds (JSON), phase_end_times (s),
                                  phase_switches (JSON: unloading viscosities, Eq. 36)
    /internal_state        (n_out, n_tri, S) 1   finite strain: every triangle's internal
                                                  variables at output_time — C_v⁻¹ of each
                                                  Maxwell branch (xx, yy, zz, xy), then the
                                                  dashpot's Green–Lagrange strain E
    /dashpot_strain_rate   (n_out, n_tri, 4) 1/s  finite strain with a dashpot: its Ė there
    /experiment/time, /experiment/force            s, N  (when the config gives a force file)
    /experiment/distance                           m     (when the force file has a distance)
    /experiment/simulated_force                    N     the simulation at the measured times
    /experiment/markers/initial|held|final (M, 2)  m     (when the config gives markers)

A failed run never leaves a partial file: everything is written to a temporary file in the target
directory and renamed with :func:`os.replace` (atomic on POSIX) only when complete; several
outputs of one command are committed together (:mod:`rheosim.io.outputs`).
"""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import yaml

from rheosim import __version__
from rheosim.errors import ConfigError, DataError
from rheosim.io.outputs import OutputSet, refuse_protected, refuse_special
from rheosim.io.textfiles import short

if TYPE_CHECKING:  # imported where a file is opened: fit files and tables need no HDF5
    import h5py

#: HDF5 file format of the files written: 1.8's, whose dense attribute storage holds attributes
#: over 64 kB (a long config text, many steps' names); the oldest format refuses them after the
#: run ("object header message is too large")
H5_LIBVER = ("v108", "latest")
#: bytes of an output's name at most: its temporary (``.NAME.PID.XXXXXXXX.tmpdir``) must stay
#: within the file systems' 255-byte names
MAX_NAME_BYTES = 200


def _name_fits(path: Path, option: str) -> None:
    """ConfigError when the output's name is too long for its temporary."""
    n = len(os.fsencode(path.name))
    if n > MAX_NAME_BYTES:
        raise ConfigError(f"{option} {path.name[:40]}…: the name is {n} bytes long; expected at "
                          f"most {MAX_NAME_BYTES} (a file name may have 255, and the output is "
                          "staged under a longer temporary name)")


def _not_around_cwd(path: Path, option: str) -> None:
    """A folder output is replaced whole: never the current folder or one of its parents."""
    here = Path.cwd().resolve()
    target = Path(os.path.realpath(path))  # never raises (a symlink loop)
    if target == here or target in here.parents:
        raise ConfigError(f"{option} {path}: is the current folder or contains it; expected a "
                          "folder of its own for the output files, e.g. plots/")


def _writable_parent(path: Path, option: str) -> None:
    """The nearest existing ancestor of ``path`` must be a writable directory."""
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise ConfigError(f"{option} {path}: {parent} is a file, not a folder; expected a path "
                          "inside a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ConfigError(f"{option} {path}: the folder {parent} is not writable")


#: what each kind of output file is, by the suffixes its name may end with (the first is the
#: one the message suggests): a results file named o.txt, or a fit file named fit.h5, is a
#: mix-up of arguments (the next command that reads it by its name would be refused)
OUTPUT_KINDS = {"hdf5": ((".h5", ".hdf5"), "an HDF5 file"),
                "yaml": ((".yaml", ".yml"), "a YAML fit file"),
                "png": ((".png",), "a PNG image"),
                "csv": ((".csv",), "a CSV table"),
                "json": ((".json",), "a JSON table")}


def check_output_file(path: Path | str, option: str = "--output",
                      inputs: Sequence[Path | str | None] = (), kind: str | None = None) -> Path:
    """Check, before any work, that ``path`` can be written as a file; return it as a Path.

    Refused: an existing folder at ``path``, a file where a parent folder should be, a folder
    that is not writable, and any of the command's ``inputs`` (an output must never overwrite
    the config or data it is made from); with ``kind`` (a key of OUTPUT_KINDS), a name whose
    suffix is not that kind's. An existing file at ``path`` is replaced.

    Raises
    ------
    ConfigError
        One line naming the option, the path and what is expected.
    """
    path = Path(path)
    _name_fits(path, option)
    if path.is_dir():
        suffix = OUTPUT_KINDS[kind][0][0] if kind is not None else (path.suffix or ".h5")
        raise ConfigError(f"{option} {path}: is an existing folder; expected a file name, "
                          f"e.g. {path / ('output' + suffix)}")
    for given in inputs:  # realpath: never raises (a symlink loop is the reader's message)
        if given is not None and os.path.realpath(path) == os.path.realpath(given):
            raise ConfigError(f"{option} {path}: is also an input of this command; expected a "
                              "new file name (outputs never overwrite inputs)")
    _writable_parent(path, option)
    refuse_special(path, option)
    refuse_protected(path, option)
    # last: an input, a read-only file or a missing folder is the more telling message
    if kind is not None and path.suffix.lower() not in OUTPUT_KINDS[kind][0]:
        suffixes, what = OUTPUT_KINDS[kind]
        raise ConfigError(f"{option} {path}: expected a name ending {' or '.join(suffixes)} "
                          f"(this command writes {what}), e.g. "
                          f"{path.with_suffix(suffixes[0]).name}")
    return path


def check_output_dir(path: Path | str, option: str = "--output",
                     names: Sequence[str] = ()) -> Path:
    """Check, before any work, that ``path`` is an existing folder or can be created as one.

    A read-only folder, or a read-only file among ``names`` (the files the command writes into
    it), is refused.

    Raises
    ------
    ConfigError
        ``path`` is an existing file, or its nearest existing ancestor is not a writable folder.
    """
    path = Path(path)
    _name_fits(path, option)
    _not_around_cwd(path, option)
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{option} {path}: is an existing file; expected a folder (existing "
                          "or new) for the output files")
    if path.is_dir():
        if not os.access(path, os.W_OK | os.X_OK):
            raise ConfigError(f"{option} {path}: the folder is not writable")
        refuse_protected(path, option)
        for name in names:
            refuse_protected(path / name, option)
        return path
    _writable_parent(path, option)
    return path


@contextlib.contextmanager
def atomic_output(path: Path | str) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; rename it to ``path`` only if the block succeeds.

    The parent directory is created when needed. On any exception the temporary file is removed
    and ``path`` is left untouched. A read-only ``path`` is refused (ConfigError); stale
    temporaries of ``path`` from killed runs are removed (:mod:`rheosim.io.outputs`).
    """
    with OutputSet() as out:
        yield out.file(path)


def write_yaml(path: Path | str, data: dict, header: str = "") -> None:
    """Write a mapping as YAML, atomically; ``header`` lines are written as ``#`` comments."""
    text = "".join(f"# {line}\n" for line in header.splitlines())
    text += yaml.safe_dump(data, sort_keys=False, allow_unicode=True, width=100)
    with atomic_output(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


@dataclass(frozen=True)
class Results:
    """The content of a results file (see the module docstring for shapes and units)."""

    nodes: np.ndarray
    triangles: np.ndarray
    time: np.ndarray
    plate_force: np.ndarray
    output_time: np.ndarray
    displacement: np.ndarray
    initial_shape: np.ndarray
    held_shape: np.ndarray
    final_shape: np.ndarray
    model: dict = field(default_factory=dict)
    protocol: dict = field(default_factory=dict)
    experiment_time: np.ndarray | None = None
    experiment_force: np.ndarray | None = None
    markers: dict[str, np.ndarray] | None = None
    attrs: dict = field(default_factory=dict)
    force_grid_time: np.ndarray | None = None
    force_grid: np.ndarray | None = None
    plate_position: np.ndarray | None = None
    contact_width: np.ndarray | None = None
    phase_shapes: dict[str, np.ndarray] | None = None
    experiment_distance: np.ndarray | None = None
    section: dict = field(default_factory=lambda: {"kind": "plane-strain"})
    #: material regions: dicts {name, elements, E, c, alpha, dashpot, dashpot_alpha, spring,
    #: poisson, density} (SI), () for one material
    regions: tuple = ()
    simulated_force: np.ndarray | None = None


_MODEL_ATTRS = ("dashpot", "dashpot_alpha", "spring", "poisson", "density")


def _regions(f: h5py.File) -> tuple:
    """The ``/regions`` groups in order (() when absent)."""
    if "regions" not in f:
        return ()
    out = []
    for k in sorted(f["regions"], key=int):
        g = f["regions"][k]
        a = g.attrs
        name = a["name"].decode() if isinstance(a["name"], bytes) else str(a["name"])
        out.append({"name": name, **{key: np.asarray(g[key]) for key in
                                     ("elements", "E", "c", "alpha")},
                    **{key: float(a[key]) for key in _MODEL_ATTRS}})
    return tuple(out)


def checksummed(shape: tuple) -> dict:
    """create_dataset's options for a Fletcher-32 checksum of every chunk: HDF5 then refuses
    to read a chunk whose bytes changed (one byte overwritten in a results file was exported
    as different numbers, exit 0). Scalars and empty datasets cannot be chunked: none."""
    return {"fletcher32": True} if len(shape) and int(np.prod(shape)) > 0 else {}


def _put(group: h5py.Group, name: str, data, units: str, description: str = "") -> None:
    arr = np.asarray(data)
    # node indices as int64, every quantity as float64 (a modulus given as an int is a number:
    # the reader refuses integers in place of quantities)
    index = units == "1" and np.issubdtype(arr.dtype, np.integer)
    arr = arr.astype(np.int64) if index else arr.astype(np.float64)
    ds = group.create_dataset(name, data=arr, **checksummed(arr.shape))
    ds.attrs["units"] = units
    if description:
        ds.attrs["description"] = description


def write_results(path: Path | str, res: Results, config_text: str = "",
                  config_path: str = "") -> None:
    """Write a results file atomically (layout in the module docstring)."""
    import h5py

    with atomic_output(path) as tmp, h5py.File(tmp, "w", libver=H5_LIBVER) as f:
        write_results_into(f, res, config_text, config_path)


class DisplacementSink:
    """``/displacement`` written one stored shape at a time (``sink(j, u)``, u (n_nodes, 2) in m)
    into an open results file: for runs whose displacements would not fit in memory."""

    def __init__(self, f: h5py.File, n_nodes: int) -> None:
        self.ds = f.create_dataset("displacement", shape=(0, n_nodes, 2),
                                   maxshape=(None, n_nodes, 2), chunks=(1, n_nodes, 2),
                                   dtype=np.float64, fletcher32=True)
        self.ds.attrs["units"] = "m"
        self.ds.attrs["description"] = "node displacements (time, node, xy)"

    def __call__(self, j: int, u: np.ndarray) -> None:
        if j >= self.ds.shape[0]:
            self.ds.resize(j + 1, axis=0)
        self.ds[j] = u


class StateSink:
    """``/internal_state`` and ``/dashpot_strain_rate`` of a finite-strain run written one
    stored output at a time (``sink(j, s, rate)``: s (n_tri, S), rate (n_tri, 4) in 1/s or
    None) into an open results file: with the displacements, what ``export`` needs to draw
    the run's stresses."""

    def __init__(self, f: h5py.File, n_tri: int, n_state: int, dashpot: bool) -> None:
        self.state = self._dataset(f, "internal_state", n_tri, n_state, "1",
                                   "internal variables per triangle at output_time: C_v^-1 "
                                   "of each Maxwell branch (xx, yy, zz, xy), then the "
                                   "dashpot's Green-Lagrange strain")
        self.rate = (self._dataset(f, "dashpot_strain_rate", n_tri, 4, "1/s",
                                   "the dashpot's Green-Lagrange strain rate (xx, yy, zz, xy)")
                     if dashpot else None)

    @staticmethod
    def _dataset(f: h5py.File, name: str, n: int, k: int, units: str, description: str):
        ds = f.create_dataset(name, shape=(0, n, k), maxshape=(None, n, k), chunks=(1, n, k),
                              dtype=np.float64, fletcher32=True)
        ds.attrs["units"], ds.attrs["description"] = units, description
        return ds

    def __call__(self, j: int, s: np.ndarray, rate: np.ndarray | None) -> None:
        for ds, value in ((self.state, s), (self.rate, rate)):
            if ds is None:
                continue
            if j >= ds.shape[0]:
                ds.resize(j + 1, axis=0)
            ds[j] = value


def _put_schedule(f: h5py.File, res: Results) -> None:
    """The plate's position and contact width, the shapes at every phase end, the measured
    distance (datasets a results file has when the run or the data gave them)."""
    if res.plate_position is not None:
        _put(f, "plate_position", res.plate_position, "m",
             "plate displacement from first touch, positive down (NaN: plate taken away)")
    if res.contact_width is not None:
        _put(f, "contact_width", res.contact_width, "m",
             "length of the top surface in contact with the plate")
    ends = res.protocol.get("phase_end_times", ())
    for (name, shape), end in zip((res.phase_shapes or {}).items(), ends, strict=False):
        _put(f, f"shapes/steps/{name}", shape, "m", f"node positions at the end of {name}")
        f[f"shapes/steps/{name}"].attrs["end_time"] = float(end)
    if res.experiment_distance is not None:
        _put(f, "experiment/distance", res.experiment_distance, "m",
             "measured plate travel from first touch, positive down")


def _put_body(f: h5py.File, res: Results) -> None:
    """The body beside the mesh: the section (/mesh attributes kind, thickness) and the
    material regions (/regions/<k>)."""
    for key, value in res.section.items():  # kind; thickness (m) of a plane section
        if value is not None:
            f["mesh"].attrs[key] = value
    for k, r in enumerate(res.regions):
        base = f"regions/{k}"
        _put(f, f"{base}/elements", np.asarray(r["elements"], np.int64), "1",
             "element indices of the region")
        for key, unit in (("E", "Pa"), ("c", "Pa*s"), ("alpha", "Pa*s")):
            _put(f, f"{base}/{key}", r.get(key, ()), unit)
        f[base].attrs["name"] = str(r["name"])
        for key in _MODEL_ATTRS:
            f[base].attrs[key] = float(r.get(key, 0.0))


def write_results_into(f: h5py.File, res: Results, config_text: str = "",
                       config_path: str = "") -> None:
    """Write a results object into an open HDF5 file (``/displacement`` unless already there)."""
    f.attrs["rheosim_version"] = __version__
    f.attrs["config"] = config_text
    f.attrs["config_path"] = str(config_path)
    f.attrs["created"] = datetime.now(UTC).isoformat(timespec="seconds")
    for key, value in res.attrs.items():
        f.attrs[key] = value
    _put(f, "mesh/nodes", res.nodes, "m", "initial node positions (x, y)")
    _put(f, "mesh/triangles", res.triangles, "1", "node indices of each triangle")
    _put_body(f, res)
    _put(f, "time", res.time, "s", "times of the plate-force samples")
    _put(f, "plate_force", res.plate_force, "N", "plate force, positive in compression")
    if res.force_grid_time is not None:
        _put(f, "force_grid/time", res.force_grid_time, "s", "uniform time grid")
        _put(f, "force_grid/plate_force", res.force_grid, "N",
             "plate force on the grid (interpolant of the samples)")
    _put(f, "output_time", res.output_time, "s", "times of the stored displacements")
    if "displacement" not in f:
        _put(f, "displacement", res.displacement, "m", "node displacements (time, node, xy)")
    _put(f, "shapes/initial", res.initial_shape, "m", "node positions before pushing")
    _put(f, "shapes/held", res.held_shape, "m", "node positions at the end of holding")
    _put(f, "shapes/final", res.final_shape, "m", "node positions at the final time")
    m = res.model
    _put(f, "model/E", m.get("E", ()), "Pa", "Maxwell spring moduli E_i")
    _put(f, "model/c", m.get("c", ()), "Pa*s", "Maxwell viscous moduli c_i")
    _put(f, "model/alpha", m.get("alpha", ()), "Pa*s", "dual-moduli offsets alpha_i")
    for key in _MODEL_ATTRS:
        f["model"].attrs[key] = float(m.get(key, 0.0))
    f["model"].attrs["strain"] = str(m.get("strain", "small"))
    if m.get("strain") == "finite":
        f["model"].attrs["stiffening_law"] = str(m.get("stiffening_law", "neo-hookean"))
        f["model"].attrs["stiffening_w"] = float(m.get("stiffening_w", 0.0))
    g = f.create_group("protocol")
    for key, value in res.protocol.items():
        g.attrs[key] = json.dumps(list(value)) if key in _JSON_ATTRS else value
    if res.experiment_time is not None:
        _put(f, "experiment/time", res.experiment_time, "s", "measured force sample times")
        _put(f, "experiment/force", res.experiment_force, "N", "measured plate force")
        if res.simulated_force is not None:
            _put(f, "experiment/simulated_force", res.simulated_force, "N",
                 "simulated plate force at the measured times (BDF2 interpolant)")
    _put_schedule(f, res)
    if res.markers is not None:
        for key in ("initial", "held", "final"):
            _put(f, f"experiment/markers/{key}", res.markers[key], "m",
                 f"measured marker positions, {key} shape")


def _section_attrs(group: h5py.Group) -> dict:
    """/mesh's section attributes (files before sections were plane strain)."""
    kind = group.attrs.get("kind", "plane-strain")
    out = {"kind": kind.decode() if isinstance(kind, bytes) else str(kind)}
    if "thickness" in group.attrs:
        out["thickness"] = float(group.attrs["thickness"])
    return out


_JSON_ATTRS = ("phase_names", "phase_kinds", "phase_switches")


def _protocol_attrs(group: h5py.Group) -> dict:
    """/protocol's attributes: numbers as float, kind as str, phase lists as lists."""
    out = {}
    for key, value in group.attrs.items():
        if isinstance(value, bytes):
            value = value.decode()
        if key in _JSON_ATTRS:
            out[key] = json.loads(value)
        elif key == "kind":
            out[key] = str(value)
        elif np.ndim(value):
            out[key] = np.asarray(value, dtype=float)
        else:
            out[key] = float(value)
    out.setdefault("kind", "push-hold")  # files written before schedules
    return out


def _phase_shapes(f: h5py.File) -> dict[str, np.ndarray] | None:
    """/shapes/steps in time order (HDF5 lists names alphabetically: step10 before step2)."""
    if "shapes/steps" not in f:
        return None
    items = sorted(f["shapes/steps"].items(), key=lambda kv: float(kv[1].attrs["end_time"]))
    return {k: np.asarray(v) for k, v in items}


def _model_attr(value):
    """A /model attribute as read: text (strain, stiffening_law) as str, numbers as float."""
    if isinstance(value, bytes | str):
        return value.decode() if isinstance(value, bytes) else str(value)
    return float(value)


def read_results(path: Path | str, displacement: bool = True) -> Results:
    """Read a results file written by :func:`write_results`.

    ``displacement=False`` leaves ``/displacement`` on disk (an empty (0, n_nodes, 2) array):
    what ``report`` needs, for results files larger than memory.

    Raises
    ------
    DataError
        The file is missing or is not a rheosim results file.
    """
    import h5py

    from rheosim.io.textfiles import check_regular

    path = Path(path)
    check_regular(path, DataError, "results")
    try:
        with h5py.File(path, "r") as f:
            get = lambda name: _numbers(path, f, name)  # noqa: E731
            exp = "experiment" in f
            res = Results(
                nodes=get("mesh/nodes"), triangles=get("mesh/triangles"), time=get("time"),
                plate_force=get("plate_force"), output_time=get("output_time"),
                displacement=get("displacement") if displacement else np.zeros(
                    (0, *f["displacement"].shape[1:])), initial_shape=get("shapes/initial"),
                held_shape=get("shapes/held"), final_shape=get("shapes/final"),
                model={**{k: get(f"model/{k}") for k in ("E", "c", "alpha")},
                       **{k: _model_attr(v) for k, v in f["model"].attrs.items()}},
                protocol=_protocol_attrs(f["protocol"]),
                experiment_time=get("experiment/time") if exp and "time" in f["experiment"]
                else None,
                experiment_force=get("experiment/force") if exp and "force" in f["experiment"]
                else None,
                markers={k: get(f"experiment/markers/{k}") for k in ("initial", "held", "final")}
                if exp and "markers" in f["experiment"] else None,
                attrs={k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()},
                force_grid_time=get("force_grid/time") if "force_grid" in f else None,
                force_grid=get("force_grid/plate_force") if "force_grid" in f else None,
                plate_position=get("plate_position") if "plate_position" in f else None,
                experiment_distance=get("experiment/distance")
                if exp and "distance" in f["experiment"] else None,
                simulated_force=get("experiment/simulated_force")
                if exp and "simulated_force" in f["experiment"] else None,
                contact_width=get("contact_width") if "contact_width" in f else None,
                phase_shapes=_phase_shapes(f),
                section=_section_attrs(f["mesh"]),
                regions=_regions(f),
            )
            _check_written_by(path, f, res)
    except DataError:
        raise
    except (OSError, KeyError, ValueError, TypeError, AttributeError, RuntimeError) as exc:
        # RuntimeError: HDF5's own damage reports ("incorrect metadata checksum")
        why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise DataError(f"{path}: not a rheosim results file, or a damaged one "
                        f"({short(why, 80)})") from None
    _check_shapes(path, res)
    return res


_STRAINS = ("small", "finite")
_STIFFENING = ("neo-hookean", "mooney-rivlin")
_SECTIONS = ("plane-strain", "plane-stress", "axisymmetric")


def _check_written_by(path: Path, f, res: Results) -> None:
    """What every results file of this rheosim version has, checked before a command uses it
    (DataError naming the file and the item): its version (another major.minor is refused, as
    for fit files), the material of ``/model`` (:func:`_check_model`), the section, 1-D and
    strictly increasing times, and numbers in the frames."""
    import h5py

    version = res.attrs.get("rheosim_version")
    if version is not None and str(version).split(".")[:2] != __version__.split(".")[:2]:
        raise DataError(f"{path}: a results file of rheosim {version}; this is rheosim "
                        f"{__version__} (simulate the config again, or use that version)")
    _check_model(path, f, res.model)
    kind, thickness = res.section.get("kind"), res.section.get("thickness")
    if kind not in _SECTIONS:
        raise _damaged(path, f"/mesh's section kind is {kind!r}; expected one of "
                             f"{', '.join(_SECTIONS)}")
    if thickness is not None and not (np.isfinite(thickness) and thickness > 0):
        raise _damaged(path, f"/mesh's thickness is {thickness!r}; expected a positive length "
                             "in m")
    for name, t in (("/time", res.time), ("/output_time", res.output_time)):
        if t.ndim != 1 or t.size == 0:
            raise _damaged(path, f"{name} has shape {t.shape}; expected a list of times")
        if np.any(np.diff(t) <= 0):
            k = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1
            how = "goes back in time" if t[k] < t[k - 1] else "repeats a time"
            raise _damaged(path, f"{name} {how} at sample {k} ({t[k]:g} s after {t[k - 1]:g} "
                                 "s); expected increasing times")
    for name in ("displacement", "internal_state", "dashpot_strain_rate"):
        if name not in f:
            continue
        if not isinstance(f[name], h5py.Dataset) or f[name].ndim != 3:
            shape = getattr(f[name], "shape", "a group")
            raise _damaged(path, f"/{name} has shape {shape}; expected (output times, "
                                 f"{'nodes, 2' if name == 'displacement' else 'triangles, k'})")
        if not np.issubdtype(f[name].dtype, np.number):
            raise _damaged(path, f"/{name} holds {f[name].dtype.kind!r}-type data; expected "
                                 "numbers")


def _damaged(path: Path, what: str) -> DataError:
    return DataError(f"{path}: {what} (a damaged or hand-edited results file?)")


def _check_model(path: Path, f, m: dict) -> None:
    """/model: one finite E_i and c_i ≥ 0 per layer (and α_i), its numeric attributes finite,
    γ within (−1, ½), the strain model (a finite-strain file without it would be exported as
    small strain) and, at finite strain, the stiffening law and its w."""
    E, c, alpha = (np.asarray(m[k], dtype=float) for k in ("E", "c", "alpha"))
    if E.ndim != 1 or c.shape != E.shape or alpha.ndim != 1 or alpha.size not in (0, E.size):
        raise _damaged(path, f"/model/E {E.shape}, /model/c {c.shape}, /model/alpha "
                             f"{alpha.shape}; expected one E_i and c_i (and α_i) per layer")
    if not (np.all(np.isfinite(np.concatenate([E, c, alpha]))) and np.all(E >= 0)
            and np.all(c >= 0)):
        raise _damaged(path, "/model/E or /model/c holds a negative, NaN or infinite modulus; "
                             "expected finite moduli ≥ 0")
    for key in _MODEL_ATTRS:
        if key not in m:
            raise _damaged(path, f"/model has no {key} attribute")
        if not (isinstance(m[key], float) and np.isfinite(m[key])):
            raise _damaged(path, f"/model's {key} is {m[key]!r}; expected a finite number")
    if not -1.0 < m["poisson"] < 0.5:
        raise _damaged(path, f"/model's poisson is {m['poisson']!r}; expected a value within "
                             "(-1, 0.5)")
    finite_data = "internal_state" in f or "stiffening_law" in m
    if "strain" not in m and finite_data:
        raise _damaged(path, "/model has finite-strain data (/internal_state or a stiffening "
                             "law) but no strain attribute; expected strain = finite")
    strain = m.get("strain", "small")
    if strain not in _STRAINS:
        raise _damaged(path, f"/model's strain is {strain!r}; expected one of "
                             f"{', '.join(_STRAINS)}")
    law, w = m.get("stiffening_law"), m.get("stiffening_w")
    if strain == "finite" and (law not in _STIFFENING
                               or not (isinstance(w, float) and 0.0 <= w <= 1.0)):
        raise _damaged(path, f"/model: stiffening law {law!r} with w = {w!r}; expected one of "
                             f"{', '.join(_STIFFENING)} with w within [0, 1]")


def _numbers(path: Path, f, name: str) -> np.ndarray:
    """A dataset of numbers (DataError for text or another kind of data in its place)."""
    arr = np.asarray(f[name])
    # rheosim writes float64 (int64 for the triangles): integers in place of times or forces
    # were read truncated (an int8 /plate_force exported as 0 N, exit 0)
    kind = np.integer if name == "mesh/triangles" else np.floating
    if not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
        raise DataError(f"{path}: /{name} holds {arr.dtype.kind!r}-type data, not numbers; "
                        "expected a results file written by rheosim simulate (a damaged or "
                        "hand-edited one?)")
    if not np.issubdtype(arr.dtype, kind):
        raise DataError(f"{path}: /{name} holds {arr.dtype} numbers; expected "
                        f"{'integer node indices' if kind is np.integer else 'float64'}, as "
                        "rheosim simulate writes them (a damaged or hand-edited file?)")
    return arr


def _check_shapes(path: Path, res: Results) -> None:
    """The datasets' shapes fit together (DataError naming the two datasets): a results file
    with a dataset removed or replaced by hand is refused here, not deep in a command."""
    n = len(res.nodes) if res.nodes.ndim == 2 else -1
    pairs = [  # (a, its values, b, its values, whether b is there exactly when a is)
        ("/time", res.time, "/plate_force", res.plate_force, True),
        ("/time", res.time, "/plate_position", res.plate_position, False),
        ("/time", res.time, "/contact_width", res.contact_width, False),
        ("/force_grid/time", res.force_grid_time, "/force_grid/plate_force", res.force_grid,
         True),
        ("/experiment/time", res.experiment_time, "/experiment/force", res.experiment_force,
         True),
        ("/experiment/time", res.experiment_time, "/experiment/simulated_force",
         res.simulated_force, False),
        ("/experiment/time", res.experiment_time, "/experiment/distance",
         res.experiment_distance, False)]
    for a, x, b, y, together in pairs:
        if (x is None) != (y is None) and (together or x is None):
            have, miss = (a, b) if y is None else (b, a)
            raise DataError(f"{path}: has {have} but no {miss}; expected both (a damaged or "
                            "hand-edited results file)")
        if x is not None and y is not None and (x.ndim != 1 or np.shape(y) != x.shape):
            raise DataError(f"{path}: {b} has shape {np.shape(y)}, {a} {x.shape}; expected one "
                            "value per time (a damaged or hand-edited results file)")
    expected = {"/mesh/nodes": (n, 2), "/shapes/initial": (n, 2), "/shapes/held": (n, 2),
                "/shapes/final": (n, 2), "/output_time": (len(res.output_time),)}
    if res.displacement.size:
        expected["/displacement"] = (len(res.output_time), n, 2)
    got = {"/mesh/nodes": res.nodes, "/shapes/initial": res.initial_shape,
           "/shapes/held": res.held_shape, "/shapes/final": res.final_shape,
           "/output_time": res.output_time, "/displacement": res.displacement}
    for name, shape in expected.items():
        if got[name].shape != shape or n < 1:
            raise DataError(f"{path}: {name} has shape {got[name].shape}; expected {shape} ("
                            f"{max(n, 0)} nodes, {len(res.output_time)} output times: a damaged "
                            "or hand-edited results file)")
    _check_values(path, res, n)


def _check_values(path: Path, res: Results, n: int) -> None:
    """Times that never go back, finite nodes, one marker set shape, triangles of the nodes."""
    # /time and /output_time: strictly increasing, checked with the file (_check_written_by);
    # a measured record may repeat a time stamp, not go back
    for name, t in (("/experiment/time", res.experiment_time),):
        if t is not None and t.ndim == 1 and np.any(np.diff(t) < 0):
            k = int(np.flatnonzero(np.diff(t) < 0)[0]) + 1
            raise DataError(f"{path}: {name} goes back in time at sample {k} ({t[k]:g} s after "
                            f"{t[k - 1]:g} s); expected increasing times (a damaged or "
                            "hand-edited results file)")
    if not np.all(np.isfinite(res.nodes)):
        raise DataError(f"{path}: /mesh/nodes has a non-finite coordinate (a damaged or "
                        "hand-edited results file)")
    # what a run always writes finite (the plate position is NaN once the plate is away, by
    # design; /displacement is checked frame by frame where it is read, by export)
    for name, x in (("/time", res.time), ("/plate_force", res.plate_force),
                    ("/output_time", res.output_time), ("/shapes/initial", res.initial_shape),
                    ("/shapes/held", res.held_shape), ("/shapes/final", res.final_shape),
                    ("/contact_width", res.contact_width),
                    ("/force_grid/plate_force", res.force_grid),
                    ("/experiment/time", res.experiment_time),
                    ("/experiment/force", res.experiment_force),
                    ("/experiment/simulated_force", res.simulated_force)):
        if x is not None and not np.all(np.isfinite(x)):
            bad = int(np.count_nonzero(~np.isfinite(x)))
            raise DataError(f"{path}: {name} holds NaN or inf ({bad} of {x.size} values); "
                            "expected finite numbers (a damaged or hand-edited results file)")
    for key, xy in (res.markers or {}).items():
        if xy.shape != res.markers["initial"].shape or xy.ndim != 2 or xy.shape[1] != 2:
            raise DataError(f"{path}: /experiment/markers/{key} has shape {xy.shape}, "
                            f"/experiment/markers/initial {res.markers['initial'].shape}; "
                            "expected (markers, 2) each (a damaged or hand-edited results file)")
    tri = res.triangles
    if tri.ndim != 2 or tri.shape[1] != 3 or not np.issubdtype(tri.dtype, np.integer) or \
            (tri.size and (tri.min() < 0 or tri.max() >= n)):
        raise DataError(f"{path}: /mesh/triangles is not a list of node-index triples of the "
                        f"{n} nodes (a damaged or hand-edited results file)")
