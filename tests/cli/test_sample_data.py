"""The committed sample data match what sample_data/README.md and the generator script say."""

from __future__ import annotations

import numpy as np
import pytest

from rheosim.data import check_markers_inside, read_force, read_markers
from rheosim.fe.mesh import rectangle_mesh

from .conftest import ROOT

NOMINAL_X = np.linspace(0.006, 0.054, 7)  # m, the generator's marker grid
NOMINAL_Y = np.array([0.003, 0.008, 0.013, 0.018])


@pytest.mark.parametrize("sample", ["clay", "sweets"])
def test_sample_data_as_documented(sample: str) -> None:
    force = read_force(ROOT / "sample_data" / sample / "force.csv")
    np.testing.assert_allclose(np.diff(force.time), 0.02, atol=1e-6)  # 50 Hz
    assert force.time[0] == 0.0 and force.time[-1] == pytest.approx(265.0)
    peak = force.force.max()
    # after release (t_p + t_h = 65 s) the plate is off: the record there is pure sensor noise.
    # ~9,700 samples estimate its σ to ~1 %; 5 % tolerance on the documented 0.5 % of the peak.
    noise = force.force[force.time > 70.0]
    assert abs(noise.mean()) < 4 * noise.std() / np.sqrt(noise.size)
    assert noise.std() == pytest.approx(0.005 * peak, rel=0.05)
    markers = read_markers(ROOT / "sample_data" / sample / "markers.csv")
    assert markers.initial.shape == (28, 2)
    nominal = np.array([[x, y] for y in NOMINAL_Y for x in NOMINAL_X])
    # 56 coordinates estimate the 20 µm tracking noise to ~10 %; 30 % tolerance
    assert np.std(markers.initial - nominal) == pytest.approx(20e-6, rel=0.3)
    mesh = rectangle_mesh(0.06, 0.02, 60, 20)  # the configs' mesh
    check_markers_inside(markers, mesh.nodes, mesh.triangles)
    # the held shape is pushed down under the plate, the final one partly recovered
    under = np.abs(markers.initial[:, 0] - 0.03) < 0.01
    drop_held = (markers.initial - markers.held)[under, 1].mean()
    drop_final = (markers.initial - markers.final)[under, 1].mean()
    assert 0 < drop_final < drop_held


def test_configs_mesh_bias_against_the_data_mesh_is_small_and_documented() -> None:
    """QA: the configs' 24 × 8 mesh was 2 % stiffer than the 48 × 16 mesh that made the data.
    Now the data come from a mesh twice as fine as the configs' (no inverse crime), and the gap
    in g is the ~1 % that sample_data/README.md states. g converges to first order here (the
    stick plate's edges are singular), so halving the cells halves the change: ratio ≈ 2."""
    import re

    from rheosim.config import load_config
    from rheosim.fe.quasistatic import QuasiStatic
    from rheosim.workflow import build_mesh

    readme = (ROOT / "sample_data" / "README.md").read_text()
    assert "**120 × 40**" in readme
    for sample, gamma in (("clay", 0.2902), ("sweets", 0.3353)):
        loaded = load_config(ROOT / "configs" / f"{sample}.yaml")
        m = loaded.config.geometry.mesh
        assert (m.nx, m.ny) == (60, 20)

        def g(nx: int, ny: int, gamma: float = gamma) -> float:
            mesh = rectangle_mesh(0.06, 0.02, nx, ny, "crossed")
            return QuasiStatic.build(mesh, 0.03, 0.02, 0.03).plate_force_factor(gamma)

        g_config = QuasiStatic.build(build_mesh(loaded), 0.03, 0.02, 0.03).plate_force_factor(
            gamma)
        g_coarse, g_fine = g(30, 10), g(120, 40)
        assert g_config == pytest.approx(g(60, 20), rel=1e-12)
        # first order: the change from 30×10 to 60×20 is twice that from 60×20 to 120×40 (±15 %)
        assert (g_coarse - g_config) / (g_config - g_fine) == pytest.approx(2.0, rel=0.15)
        bias = g_fine / g_config - 1
        assert -0.015 < bias < -0.005  # ~1 % stiff, as documented
        row = next(line for line in readme.splitlines() if line.startswith(f"| {sample} |"))
        documented = float(re.search(r"\| ([+-]\d+\.\d+) % \|", row).group(1)) / 100
        assert documented == pytest.approx(bias, abs=5e-5)  # the README's number, to 0.01 %
