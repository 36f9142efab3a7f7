"""The committed sample data match what sample_data/README.md and the generator script say."""

from __future__ import annotations

import re

import numpy as np
import pytest

from rheosim.commands.common import build_mesh
from rheosim.fe.body import Body
from rheosim.fe.extrapolate import RefinementLevels
from rheosim.fe.quasistatic import QuasiStatic
from rheosim.fit.markers import project_markers
from rheosim.io.config import load_config
from rheosim.io.data import read_force, read_markers

from .conftest import ROOT

GAMMA = {"clay": 0.2902, "sweets": 0.3353}


def nominal_markers(width: float = 0.06, height: float = 0.02) -> np.ndarray:
    """The generator's 37 outline markers: 25 on the top, 6 on each side face (m)."""
    top = np.column_stack([np.linspace(0.04 * width, 0.96 * width, 25), np.full(25, height)])
    ys = np.linspace(0.1 * height, 0.9 * height, 6)
    return np.vstack([top, np.column_stack([np.zeros(6), ys]),
                      np.column_stack([np.full(6, width), ys])])


@pytest.mark.parametrize("sample", ["clay", "sweets"])
def test_sample_data_as_documented(sample: str) -> None:
    force = read_force(ROOT / "sample_data" / sample / "force.csv")
    np.testing.assert_allclose(np.diff(force.time), 0.02, atol=1e-6)  # 50 Hz
    assert force.time[0] == 0.0 and force.time[-1] == pytest.approx(265.0)
    peak = force.force.max()
    # after release (t_p + t_h = 65 s) the plate is off: the record there is pure sensor noise.
    # ~10,000 samples estimate its σ to ~1 %; 5 % tolerance on the documented 0.5 % of the peak.
    noise = force.force[force.time > 65.5]
    assert abs(noise.mean()) < 4 * noise.std() / np.sqrt(noise.size)
    assert noise.std() == pytest.approx(0.005 * peak, rel=0.05)
    markers = read_markers(ROOT / "sample_data" / sample / "markers.csv").markers
    nominal = nominal_markers()
    assert markers.initial.shape == nominal.shape
    # 74 coordinates estimate the 20 µm tracking noise to ~8 %; 30 % tolerance
    assert np.std(markers.initial - nominal) == pytest.approx(20e-6, rel=0.3)
    mesh = build_mesh(load_config(ROOT / "configs" / f"{sample}.yaml"))
    proj = project_markers(mesh, markers.initial)
    # outline markers photographed with noise: about half outside, none by more than 5 σ
    assert 8 <= proj.n_projected <= 30 and proj.max_distance < 5 * 20e-6
    # the held shape is pushed down under the plate, the final one partly recovered
    under = np.abs(markers.initial[:, 0] - 0.03) < 0.01
    drop_held = (markers.initial - markers.held)[under, 1].mean()
    drop_final = (markers.initial - markers.final)[under, 1].mean()
    assert 0 < drop_final < drop_held


@pytest.mark.parametrize("sample", ["clay", "sweets"])
def test_readme_g_is_the_continuum_and_the_configs_extrapolation_agrees(sample: str) -> None:
    """The README's continuum g (from a 96 × 32 family) against the fits' own extrapolation from
    the configs' 40 × 20 mesh (an independent, 2.4 × coarser family): they agree within the
    latter's reported uncertainty, while the configs' mesh alone is > 1 % stiff."""
    readme = (ROOT / "sample_data" / "README.md").read_text()
    row = next(line for line in readme.splitlines() if line.startswith(f"| {sample} |"))
    g_cont, g_conf = (float(v) for v in re.search(r"\| (\d\.\d+) / (\d\.\d+) \(", row).groups())
    loaded = load_config(ROOT / "configs" / f"{sample}.yaml")
    p = loaded.config.protocol
    quasi = QuasiStatic.build(Body(build_mesh(loaded), 0.03, 1000.0), p.plate.width, 0.03)
    assert quasi.plate_force_factor(GAMMA[sample]) == pytest.approx(g_conf, abs=1e-5)
    cp = RefinementLevels.build(quasi).push(GAMMA[sample])
    assert g_conf / g_cont - 1 > 0.01
    assert abs(cp.g - g_cont) <= cp.g_uncertainty + 1e-5  # README rounds g to 1e-5 m
