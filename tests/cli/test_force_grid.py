"""solver.force_interval: the plate force also on a uniform grid in the results file (issue 10),
beside /time and /plate_force, which stay the force's own samples at the accepted steps."""

from __future__ import annotations

import h5py
import numpy as np

from rheosim.commands.simulate import run_simulate

from .conftest import ROOT


def test_force_grid_is_the_interpolant_of_the_samples(tmp_path) -> None:
    out = tmp_path / "r.h5"
    coarse = ["geometry.mesh.nx=12", "geometry.mesh.ny=4", "solver.force_interval=0.02"]
    run_simulate(ROOT / "configs" / "clay.yaml", out, overrides=coarse)
    with h5py.File(out) as f:
        t, force = f["time"][()], f["plate_force"][()]
        tg, fg = f["force_grid/time"][()], f["force_grid/plate_force"][()]
        assert f["force_grid/time"].attrs["units"] == "s"
    assert t.size < 1000  # adaptive: the samples are the accepted steps, not the grid
    np.testing.assert_allclose(np.diff(tg), 0.02, rtol=1e-9)
    assert tg[0] == 0.0 and tg[-1] > 265.0 - 0.02
    on_samples = np.isin(np.round(tg, 9), np.round(t, 9))
    assert on_samples.sum() >= 3
    np.testing.assert_allclose(fg[on_samples], force[np.isin(np.round(t, 9), np.round(tg, 9))],
                               rtol=0, atol=1e-9 * force.max())
    # between samples the grid follows the smooth force (hold: relaxation, within 1e-3 of the
    # chord through the neighbouring samples)
    hold = (tg > 6.0) & (tg < 64.0)
    chord = np.interp(tg[hold], t, force)
    assert np.abs(fg[hold] - chord).max() < 1e-3 * force.max()
