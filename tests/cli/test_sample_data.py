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
    mesh = rectangle_mesh(0.06, 0.02, 48, 16)  # the configs' mesh
    check_markers_inside(markers, mesh.nodes, mesh.triangles)
    # the held shape is pushed down under the plate, the final one partly recovered
    under = np.abs(markers.initial[:, 0] - 0.03) < 0.01
    drop_held = (markers.initial - markers.held)[under, 1].mean()
    drop_final = (markers.initial - markers.final)[under, 1].mean()
    assert 0 < drop_final < drop_held
