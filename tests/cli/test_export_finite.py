"""Finite-strain fields for ParaView: ``simulate --fields`` and ``export`` of a finite-strain
results file (issue 19 §1 for ``material.strain: finite``).

configs/tpa_large.yaml on a 4 × 4 mesh (two 35 % bites of a cylinder, lift-off between them):

* both paths write the same files — the engine's output events (``--fields``) and the states the
  results file stores (``export``) go through one writer — and meshio reads them back;
* the stresses balance the plate: for any body between a flat plate at height h and the floor
  (y = 0), Σ_a f_int,a,y · y_a = Σ_e V_e (P Fᵀ)_yy = Σ_e V_e J_e σ_yy,e exactly for linear
  triangles (the axisymmetric hoop row has no y part), and at equilibrium the internal forces
  at the plate's nodes are the plate force, so Σ_e V_e J_e σ_yy,e = −F (H − d). Checked at the
  output times that are step times to 1e-4 of the peak (inertia and the Newton tolerance;
  observed ≤ 4e-6) and at every output time to 2e-3 (the quadratic dense output between steps
  against the force's linear interpolant; observed 4e-4) — an independent check of the
  exported Cauchy stress by the balance, not by the law;
* a finite-strain results file without its states is refused in one line, exit 2.
"""

from __future__ import annotations

from pathlib import Path

import h5py
import meshio
import numpy as np
import pytest

from rheosim.fe.assembly import Section, element_volumes

from .conftest import ROOT, invoke

SMALL = ["--set", "geometry.mesh.nx=4", "--set", "geometry.mesh.ny=4", "-q"]


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> tuple[Path, Path]:
    d = tmp_path_factory.mktemp("finite_fields")
    res = d / "r.h5"
    code, err = invoke(["simulate", ROOT / "configs" / "tpa_large.yaml", "-o", res,
                        "--fields", d / "sim_fields", *SMALL])
    assert code == 0, err
    return res, d / "sim_fields"


def _datasets(path: Path) -> dict[str, np.ndarray]:
    out = {}
    with h5py.File(path) as f:
        f.visititems(lambda n, o: out.__setitem__(n, o[()]) if isinstance(o, h5py.Dataset)
                     else None)
    return out


def test_simulate_fields_and_export_write_the_same_files(run, tmp_path: Path) -> None:
    res, sim_fields = run
    code, err = invoke(["export", res, "-o", tmp_path / "fields", "-q"])
    assert code == 0, err
    a, b = _datasets(sim_fields / "fields.h5"), _datasets(tmp_path / "fields" / "fields.h5")
    assert a.keys() == b.keys()
    for name in a:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    assert (sim_fields / "fields.xdmf").read_text() == \
        (tmp_path / "fields" / "fields.xdmf").read_text()
    assert (sim_fields / "curves.csv").read_text() == \
        (tmp_path / "fields" / "curves.csv").read_text()


def test_fields_read_back_with_meshio_and_balance_the_plate(run) -> None:
    res, folder = run
    reader = meshio.xdmf.TimeSeriesReader(str(folder / "fields.xdmf"))
    points, cells = reader.read_points_cells()
    with h5py.File(res) as f:
        nodes, tri = f["mesh/nodes"][()], f["mesh/triangles"][()]
        u, out_t = f["displacement"][()], f["output_time"][()]
        t, force, d = f["time"][()], f["plate_force"][()], f["plate_position"][()]
    np.testing.assert_allclose(points[:, :2], nodes, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(cells[0].data, tri)
    assert reader.num_steps == out_t.size > 30
    volume = element_volumes(nodes, tri, Section("axisymmetric", None))
    height = nodes[:, 1].max()
    peak = float(np.max(force)) * height
    at_steps = 0
    for j in range(reader.num_steps):
        time, point_data, cell_data = reader.read_data(j)
        assert time == out_t[j]
        np.testing.assert_array_equal(point_data["displacement"][:, :2], u[j])
        sigma = cell_data["stress"][0].reshape(-1, 3, 3)
        np.testing.assert_array_equal(sigma, np.swapaxes(sigma, 1, 2))  # symmetric
        parts = [k for k in cell_data if k.startswith("stress_branch")]
        assert len(parts) == 2
        np.testing.assert_allclose(sum(cell_data[k][0] for k in parts), cell_data["stress"][0],
                                   rtol=1e-12, atol=1e-9)
        J = cell_data["volume_ratio"][0]
        F = cell_data["deformation_gradient"][0].reshape(-1, 3, 3)
        np.testing.assert_allclose(J, np.linalg.det(F), rtol=1e-12)
        lhs = float(np.sum(volume * J * sigma[:, 1, 1]))
        k = int(np.searchsorted(t, time))
        exact = k < t.size and t[k] == time
        if exact:
            f_j, d_j = force[k], d[k]
            at_steps += 1
        else:
            f_j, d_j = np.interp(time, t, force), np.interp(time, t, np.nan_to_num(d))
        rhs = -f_j * (height - (0.0 if np.isnan(d_j) else d_j))
        assert abs(lhs - rhs) <= (1e-4 if exact else 2e-3) * peak, (time, lhs, rhs)
    assert at_steps >= 5
    # at the deepest point the cylinder is compressed: J < 1 somewhere, true strain ~ ln 0.65
    with h5py.File(folder / "fields.h5") as f:
        deepest = int(np.argmin(np.abs(out_t - 3.5)))
        eps = f[f"strain/{deepest:06d}"][()].reshape(-1, 3, 3)
    assert eps[:, 1, 1].min() < np.log(0.75)


def test_export_of_a_finite_results_file_without_its_states_is_refused(run, tmp_path: Path):
    res, _ = run
    copy = tmp_path / "old.h5"
    copy.write_bytes(res.read_bytes())
    with h5py.File(copy, "a") as f:
        del f["internal_state"]
    code, err = invoke(["export", copy, "-o", tmp_path / "fields"])
    assert code == 2 and "/internal_state" in err and "\n" not in err, err
    assert not (tmp_path / "fields").exists()


@pytest.mark.parametrize("name", ["internal_state", "plate_force"])
def test_one_changed_byte_is_refused(run, tmp_path: Path, name: str) -> None:
    """Every dataset carries a Fletcher-32 checksum: one byte flipped on disk in a stored state
    was exported as other numbers, exit 0 (in the force: reported)."""
    res, _ = run
    copy = tmp_path / "flipped.h5"
    copy.write_bytes(res.read_bytes())
    with h5py.File(copy, "r") as f:
        ds = f[name]
        assert ds.fletcher32
        offset = ds.id.get_chunk_info(ds.id.get_num_chunks() - 1).byte_offset
    data = bytearray(copy.read_bytes())
    data[offset + 17] ^= 0x04
    copy.write_bytes(bytes(data))
    for cmd in ("export", "report"):
        code, err = invoke([cmd, copy, "-o", tmp_path / cmd, "-q"])
        if cmd == "report" and name == "internal_state":
            continue  # the report reads no stored states
        assert code == 2 and str(copy) in err and "\n" not in err, err
        assert not (tmp_path / cmd).exists()


def _nan_state(f):
    f["internal_state"][3] = np.nan


def _crushed(f):
    # triangles turned inside out (within PLAUSIBLE: 1e4 × is refused as no run's state)
    f["displacement"][3] = 1e2 * f["displacement"][3]


def _unknown_law(f):
    f["model"].attrs["stiffening_law"] = "ogden"


def _no_strain(f):  # was exported as a small-strain run: strain fields of zeros, exit 0
    del f["model"].attrs["strain"]


def _huge_state(f):  # overflowed to inf/NaN fields with two warnings, exit 0
    f["internal_state"][3, 5, 0] = 1e300


def _flat_mesh(f):  # the mesh's own message, naming no file
    f["mesh/nodes"][...] = 0.0


@pytest.mark.parametrize(("damage", "words"), [
    (_nan_state, "/internal_state output 3"), (_crushed, "det F > 0"),
    (_unknown_law, "/model: stiffening law"), (_no_strain, "no strain attribute"),
    (_huge_state, "/internal_state output 3 (t = 1.5 s) holds 1e+300"),
    (_flat_mesh, "/mesh: triangle 0")])
def test_export_of_a_damaged_finite_results_file_is_one_line(run, tmp_path: Path, damage,
                                                             words: str) -> None:
    """Each would have exported NaN fields or stopped with the law's bare message."""
    res, _ = run
    copy = tmp_path / "damaged.h5"
    copy.write_bytes(res.read_bytes())
    with h5py.File(copy, "a") as f:
        damage(f)
    code, err = invoke(["export", copy, "-o", tmp_path / "fields"])
    assert code == 2 and words in err and str(copy) in err and "\n" not in err, err
    assert not (tmp_path / "fields").exists()


def test_export_takes_each_phase_law_as_the_run_did(tmp_path: Path) -> None:
    """Dual moduli with a parallel dashpot (c_d ± α_d by phase, Eq. 36): the dashpot's stress
    is the only field the phase's law changes, and export (the law from /model and the
    protocol's phase switches) writes what the run's own events did."""
    res = tmp_path / "r.h5"
    dual = ("material.branches=[{type: maxwell, E: 3.0e4, c: 6.0e5, alpha: 2.0e5}, "
            "{type: maxwell, E: 6.0e4, c: 3.0e4}, {type: dashpot, c: 3000, alpha: 2000}]")
    code, err = invoke(["simulate", ROOT / "configs" / "tpa_large.yaml", "-o", res, "--fields",
                        tmp_path / "live", "--set", dual, *SMALL])
    assert code == 0, err
    code, err = invoke(["export", res, "-o", tmp_path / "again", "-q"])
    assert code == 0, err
    a, b = _datasets(tmp_path / "live" / "fields.h5"), _datasets(tmp_path / "again" / "fields.h5")
    assert any(k.startswith("stress_dashpot/") for k in a)
    for name in a:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    with h5py.File(res) as f:
        switches = f["protocol"].attrs["phase_switches"]
    assert "true" in str(switches).lower()  # the unloading viscosities do hold somewhere


CRUST = ("material.regions=[{name: crust, where: {y_min: 0.008}, density: 1100, poisson: 0.4, "
         "branches: [{type: maxwell, E: 9.0e4, c: 9.0e5}]}]")


def test_finite_regions_simulate_export_report_and_the_fit_refused(tmp_path: Path) -> None:
    """A crust region (one Maxwell branch) on tpa_large's cylinder (two) at finite strain:
    simulate (the crust stiffens it), --fields and export write the same files — each
    element's fields by its region's law, a branch the crust lacks NaN there —, report runs;
    fit-force says in one line that it fits one material at finite strain, exit 2."""
    cfg = ROOT / "configs" / "tpa_large.yaml"
    res = tmp_path / "r.h5"
    code, err = invoke(["simulate", cfg, "-o", res, "--fields", tmp_path / "live", "--set",
                        CRUST, *SMALL])
    assert code == 0, err
    plain = tmp_path / "plain.h5"
    code, err = invoke(["simulate", cfg, "-o", plain, *SMALL])
    assert code == 0, err
    with h5py.File(res) as a, h5py.File(plain) as b:
        assert "regions" in a and a["internal_state"].shape[2] == 8
        assert a["plate_force"][()].max() > 1.05 * b["plate_force"][()].max()
        crust = a["regions/0/elements"][()]
    code, err = invoke(["export", res, "-o", tmp_path / "again", "-q"])
    assert code == 0, err
    live, again = _datasets(tmp_path / "live" / "fields.h5"), \
        _datasets(tmp_path / "again" / "fields.h5")
    assert live.keys() == again.keys()
    for name in live:
        np.testing.assert_array_equal(live[name], again[name], err_msg=name)
    last = max(k for k in live if k.startswith("stress_branch2/"))
    b2 = live[last]
    assert np.isnan(b2[crust]).all() and np.isfinite(np.delete(b2, crust, axis=0)).all()
    total = live[last.replace("stress_branch2", "stress")]
    parts = live[last.replace("stress_branch2", "stress_branch1")] + np.nan_to_num(b2)
    np.testing.assert_allclose(total, parts, rtol=1e-12, atol=1e-9)
    code, err = invoke(["report", res, "-o", tmp_path / "rep", "-q"])
    assert code == 0, err
    code, err = invoke(["fit-force", cfg, "-o", tmp_path / "fit.yaml", "--set", CRUST,
                        *SMALL[:-1]])
    assert code == 2 and "fit-force at finite strain fits one material" in err, err
    assert "\n" not in err and not (tmp_path / "fit.yaml").exists()
