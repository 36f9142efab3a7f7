"""``rheosim export``: a results file's fields for ParaView (XDMF + HDF5) and its curves (CSV).

The folder gets ``fields.xdmf`` + ``fields.h5`` (:mod:`rheosim.io.xdmf`: mesh, displacement,
strain, stress and every branch's stress at every stored output time), ``curves.csv`` (the
simulated time, plate force, plate position and contact width) and, when the results file holds
the measured curve, ``experiment.csv``. ``simulate --fields DIR`` writes the same folder at the
end of its run, from the solver's output events (:func:`open_fields`, :func:`close_fields`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rheosim.commands.common import Summary
from rheosim.errors import ConfigError, DataError, MeshError, ModelError

FIELD_NAMES = ("fields.xdmf", "fields.h5", "curves.csv", "experiment.csv")


def open_fields(staging: Path, nodes: np.ndarray, triangles: np.ndarray, section=None,
                poisson: float | None = None):
    """A :class:`rheosim.io.xdmf.FieldWriter` into a staged output folder (the sink to feed);
    ``section`` (rheosim.fe.assembly.Section) and ``poisson``: the body's."""
    from rheosim.io.xdmf import H5_NAME, FieldWriter

    return FieldWriter(staging / H5_NAME, nodes, triangles, section, poisson)


def switch_schedule(ends, switches):
    """``t → bool``: the viscosity switch of the phase holding the interval that ends at t (s)."""
    ends = np.asarray(ends, float)
    flags = [bool(s) for s in switches]

    def at(t: float) -> bool:
        if not flags:
            return False
        k = int(np.searchsorted(ends, t * (1 - 1e-12), side="left"))
        return flags[min(k, len(flags) - 1)]

    return at


def close_fields(staging: Path, writer, times, material: tuple, curves: dict,
                 experiment: dict | None = None) -> None:
    """Finish the field writer (stresses, XDMF text) and write the curve CSVs into ``staging``.

    ``material`` = (ParallelModel, poisson, switch_at[, regions]) with ``regions`` the
    (elements, model, poisson) of every material of a body with regions; ``curves`` /
    ``experiment``: columns name_unit → array (:func:`rheosim.io.xdmf.write_curves`).
    """
    model, poisson, switch_at, *regions = material
    try:
        writer.finish(times, model, poisson, switch_at, *regions)
    finally:
        writer.close()
    _write_texts(staging, writer, curves, experiment)


def _write_texts(staging: Path, writer, curves: dict, experiment: dict | None) -> None:
    """The XDMF text of a finished writer and the curve CSVs, into ``staging``."""
    from rheosim.io.xdmf import XDMF_NAME, write_curves

    (staging / XDMF_NAME).write_text(writer.xdmf(), encoding="utf-8")
    write_curves(staging / "curves.csv", curves)
    if experiment:
        write_curves(staging / "experiment.csv", experiment)


class FiniteOutputs:
    """The finite-strain engine's output events (rheosim.fe.finite.solver.StateOutput) into
    the results file's stored states (``f``: an open results file, or None) and a fields
    writer (:class:`rheosim.io.xdmf.FiniteFieldWriter`, or None): one path for both."""

    def __init__(self, f=None, writer=None) -> None:
        self.f, self.writer, self.sink = f, writer, None

    def __call__(self, out) -> None:
        from rheosim.fe.finite.fields import dashpot_rate, dashpot_rates
        from rheosim.io.results import StateSink

        parts = getattr(out.material, "parts", None)  # a body with regions: (el, material)…
        if parts is not None:
            law = tuple((el, m.law) for el, m in parts)
            rate = dashpot_rates(law, out.s_rate)
        else:
            law = out.material.law
            rate = dashpot_rate(law, out.s_rate)
        if self.f is not None:
            if self.sink is None:
                self.sink = StateSink(self.f, out.s.shape[0], out.s.shape[1], rate is not None)
            self.sink(out.index, out.s, rate)
        if self.writer is not None:
            self.writer(out.index, out.time, out.u, out.s, rate, law)


def open_finite_fields(staging: Path, mesh, section):
    """A :class:`rheosim.io.xdmf.FiniteFieldWriter` into a staged output folder."""
    from rheosim.fe.finite.kinematics import build_kinematics
    from rheosim.io.xdmf import H5_NAME, FiniteFieldWriter

    return FiniteFieldWriter(staging / H5_NAME, mesh.nodes, mesh.triangles,
                             build_kinematics(mesh, section))


def close_finite_fields(staging: Path, writer, curves: dict,
                        experiment: dict | None = None) -> None:
    """Finish a finite-strain field writer and write the XDMF text and the curve CSVs."""
    try:
        writer.finish()
    finally:
        writer.close()
    _write_texts(staging, writer, curves, experiment)


def results_finite_laws(res):
    """``t → FiniteLaw``: the law of a finite-strain results file's ``/model`` in force at
    output time t (the unloading viscosities c − α where the phase switches them, Eq. 36); with
    material regions ``t → ((elements, FiniteLaw), …)``, each region's and the rest's."""
    from rheosim.physics.finite_strain import FiniteLaw, Stiffening

    m = res.model
    model, poisson, switch_at, regions = results_material(res)
    law = str(m.get("stiffening_law", "neo-hookean"))
    stiffening = Stiffening(law, float(m.get("stiffening_w", 0.0)))

    def pair(mdl, nu):
        return (FiniteLaw(mdl.loading(), nu, stiffening), FiniteLaw(mdl.unloading(), nu,
                                                                   stiffening))

    if regions:  # (elements, model, poisson) of every region and of the rest
        parts = [(el, pair(mdl, nu)) for el, mdl, nu in regions]
        return lambda t: tuple((el, laws[1] if switch_at(t) else laws[0])
                               for el, laws in parts)
    laws = pair(model, poisson)
    return lambda t: laws[1] if switch_at(t) else laws[0]


def curve_columns(res) -> dict[str, np.ndarray]:
    """The simulated curves of a results object, columns with units in their names."""
    nan = np.full(res.time.shape, np.nan)
    return {"time_s": res.time, "plate_force_N": res.plate_force,
            "plate_position_m": nan if res.plate_position is None else res.plate_position,
            "contact_width_m": nan if res.contact_width is None else res.contact_width}


def experiment_columns(res) -> dict[str, np.ndarray] | None:
    """The measured curve of a results object (None without one)."""
    if res.experiment_time is None:
        return None
    out = {"time_s": res.experiment_time, "force_N": res.experiment_force}
    if res.experiment_distance is not None:
        out["distance_m"] = res.experiment_distance
    return out


def _model_of(m: dict):
    from rheosim.physics.models import ParallelModel

    return ParallelModel(E=tuple(m["E"]), c=tuple(m["c"]), dashpot=m.get("dashpot", 0.0),
                         spring=m.get("spring", 0.0), alpha=tuple(m.get("alpha", ())),
                         dashpot_alpha=m.get("dashpot_alpha", 0.0))


def results_material(res):
    """(ParallelModel, poisson, switch_at, regions) of a results object's ``/model``,
    ``/regions`` and ``/protocol``; regions: (elements, model, poisson) of every material of a
    body with regions (the elements no region claims get ``/model``), () without."""
    m, p = res.model, res.protocol
    model = _model_of(m)
    ends = p.get("phase_end_times", ())
    switches = p.get("phase_switches")
    if switches is None:  # files before phase_switches: push-hold switches after the hold
        release = p.get("push_time", np.inf) + p.get("hold_time", 0.0)
        switches = [float(e) > release * (1 + 1e-12) for e in ends]
    return (model, float(m["poisson"]), switch_schedule(ends, switches),
            material_parts(model, float(m["poisson"]), res.regions, len(res.triangles)))


def material_parts(model, poisson: float, regions, n_elements: int) -> tuple:
    """(elements, model, poisson) per material: each region (dicts as in
    ``rheosim.io.results.Results.regions``) and the rest with ``model``; () without regions."""
    if not regions:
        return ()
    parts = [(np.asarray(r["elements"]), _model_of(r), float(r["poisson"])) for r in regions]
    claimed = np.zeros(n_elements, dtype=bool)
    for el, _, _ in parts:
        claimed[el] = True
    rest = np.flatnonzero(~claimed)
    return tuple(parts + ([(rest, model, poisson)] if rest.size else []))


def run_export(results: Path | str, output: Path | str) -> Summary:
    """``rheosim export``: fields (XDMF + HDF5) and curves (CSV) of a results file into a folder.

    Raises
    ------
    DataError
        The results file is missing, damaged, or stores no displacements.
    """
    import h5py

    from rheosim.io.outputs import OutputSet
    from rheosim.io.results import check_output_dir, read_results

    res = read_results(results, displacement=False)
    check_output_dir(output, "--output", FIELD_NAMES)
    if res.model.get("strain") == "finite":
        return _export_finite(Path(results), Path(output), res)
    with h5py.File(results, "r") as f:
        frames = f["displacement"]
        if frames.shape[0] != res.output_time.size:
            raise DataError(f"{results}: /displacement has {frames.shape[0]} frames for "
                            f"{res.output_time.size} output times; expected one per time")
        with OutputSet() as out:
            staging = out.folder(output)
            from rheosim.fe.assembly import Section

            try:
                section = Section(res.section["kind"], res.section.get("thickness"))
                writer = open_fields(staging, res.nodes, res.triangles, section,
                                     res.model.get("poisson"))
            except (MeshError, ConfigError, ValueError) as exc:
                raise _mesh_error(Path(results), exc) from None
            size = _size(res.nodes)
            try:
                for j in range(frames.shape[0]):  # the same events as simulate's sink
                    u = _read(Path(results), frames, j)
                    _check_frame(Path(results), j, float(res.output_time[j]), u, None, None,
                                 size)
                    writer(j, u)
            except BaseException:
                writer.close()
                raise
            try:
                close_fields(staging, writer, res.output_time, results_material(res),
                             curve_columns(res), experiment_columns(res))
            except ModelError as exc:
                raise DataError(f"{results}: {exc}; expected the results of a rheosim run (a "
                                "damaged or hand-edited file?)") from None
    return _summary("export", res, writer, Path(output))


def _summary(title: str, res, writer, output: Path) -> Summary:
    """The export's summary: output times, mesh size, the fields written, the files."""
    names = [n for n in FIELD_NAMES if n != "experiment.csv" or res.experiment_time is not None]
    rows = [("output times", str(res.output_time.size)),
            ("nodes / triangles", f"{len(res.nodes)} / {len(res.triangles)}"),
            ("fields", ", ".join(n for n, _, _ in writer.fields))]
    return Summary(title, rows, [output / n for n in names])


def _export_finite(results: Path, output: Path, res) -> Summary:
    """``export`` of a finite-strain results file: its stored states (``/internal_state``,
    ``/dashpot_strain_rate``) through the fields writer of ``simulate --fields``."""
    import h5py

    from rheosim.errors import ModelError
    from rheosim.fe.assembly import Section
    from rheosim.fe.mesh import TriMesh
    from rheosim.io.outputs import OutputSet

    try:
        law_at = results_finite_laws(res)
    except ModelError as exc:
        raise DataError(f"{results}: /model: {exc}; expected the model of a rheosim run (a "
                        "damaged or hand-edited file?)") from None
    with h5py.File(results, "r") as f:
        if "internal_state" not in f:
            raise DataError(f"{results}: a finite-strain run without /internal_state (written "
                            "before rheosim stored the finite-strain state); expected the "
                            "results of a newer run: simulate the config again")
        frames, states = f["displacement"], f["internal_state"]
        rates = f["dashpot_strain_rate"] if "dashpot_strain_rate" in f else None
        n = res.output_time.size
        laws0 = law_at(0.0)
        laws0 = laws0 if isinstance(laws0, tuple) else ((None, laws0),)
        dashpot = any(law.has_dashpot for _, law in laws0)
        want = (len(res.triangles), max(law.state_size for _, law in laws0))
        if frames.shape[0] != n or states.shape != (n, *want) or \
                (dashpot and (rates is None or rates.shape != (n, want[0], 4))):
            raise DataError(f"{results}: /displacement {frames.shape}, /internal_state "
                            f"{states.shape} for {n} output times of {want[0]} triangles with "
                            f"{want[1]} internal variables; expected one frame of each per "
                            "output time (a damaged or hand-edited file?)")
        with OutputSet() as out:
            staging = out.folder(output)
            try:
                section = Section(res.section["kind"], res.section.get("thickness"))
                writer = open_finite_fields(staging, TriMesh(res.nodes, res.triangles),
                                            section)
            except (MeshError, ConfigError, ValueError) as exc:
                raise _mesh_error(results, exc) from None
            size = _size(res.nodes)
            try:
                for j, t in enumerate(res.output_time):  # the events of simulate --fields
                    u, s = _read(results, frames, j), _read(results, states, j)
                    rate = None if rates is None else _read(results, rates, j)
                    _check_frame(results, j, float(t), u, s, rate, size)
                    try:
                        writer(j, float(t), u, s, rate, law_at(float(t)))
                    except ModelError as exc:
                        raise DataError(f"{results}: output {j} (t = {float(t):.6g} s): {exc}; "
                                        "expected the state of a rheosim run (a damaged or "
                                        "hand-edited file?)") from None
            except BaseException:
                writer.close()
                raise
            close_finite_fields(staging, writer, curve_columns(res), experiment_columns(res))
    return _summary("export (finite strain)", res, writer, output)


#: the largest magnitude a stored frame's values take in any run (displacement in units of
#: the body's size, the finite-strain b_e components, dashpot strain rates in 1/s): far beyond
#: them a frame is damaged, and its fields would overflow to inf/NaN with exit 0
PLAUSIBLE = {"displacement": 1e3, "internal_state": 1e6, "dashpot_strain_rate": 1e12}


def _check_frame(results: Path, j: int, t: float, u, s, rate, size: float = 1.0) -> None:
    """DataError naming the dataset and output when a stored frame holds NaN, inf, or values
    no run gives (PLAUSIBLE; the displacement against the body's size ``size`` in m)."""
    for name, value in (("displacement", u), ("internal_state", s),
                        ("dashpot_strain_rate", rate)):
        if value is None:
            continue
        value = np.asarray(value)
        if not np.all(np.isfinite(value)):
            raise DataError(f"{results}: /{name} output {j} (t = {t:.6g} s) holds NaN or inf; "
                            "expected finite numbers (a damaged or hand-edited file?)")
        limit = PLAUSIBLE[name] * (size if name == "displacement" else 1.0)
        if value.size and float(np.abs(value).max()) > limit:
            raise DataError(f"{results}: /{name} output {j} (t = {t:.6g} s) holds "
                            f"{float(np.abs(value).max()):.3g}, beyond any run's {limit:.3g}; "
                            "expected the state of a rheosim run (a damaged or hand-edited "
                            "file?)")


def _read(results: Path, dataset, j: int) -> np.ndarray:
    """Frame j of a results dataset; a chunk HDF5 cannot read (its checksum fails: bytes
    changed on disk) is a DataError naming it."""
    try:
        return dataset[j]
    except OSError as exc:
        why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise DataError(f"{results}: {dataset.name} output {j} cannot be read ({why}); a "
                        "damaged results file (simulate the config again)") from None


def _size(nodes: np.ndarray) -> float:
    """The body's size in m: the larger side of its bounding box."""
    return float(np.ptp(np.asarray(nodes, float), axis=0).max()) if len(nodes) else 1.0


def _mesh_error(results: Path, exc: Exception) -> DataError:
    return DataError(f"{results}: /mesh: {exc} (a damaged or hand-edited results file?)")
