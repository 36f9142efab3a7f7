"""Plots a paper can take: residual panels under force panels with data, force against travel
for schedules, the most compressed / held / final shapes told apart, legends that match their
lines, one style (200 dpi) for every PNG."""

from __future__ import annotations

from pathlib import Path

import matplotlib.colors as mcolors
import numpy as np
import pytest

import rheosim.commands.plots
from rheosim.commands.common import most_compressed, write_plots
from rheosim.commands.plot_style import DPI, SIMULATED
from rheosim.fe.mesh import rectangle_mesh
from rheosim.io.results import Results


def _schedule_results(measured: bool = True) -> Results:
    """A two-bite schedule: down 5 mm, up, hold, down 4 mm, up; shapes at every phase end."""
    mesh = rectangle_mesh(0.06, 0.02, 6, 3)
    t = np.linspace(0.0, 25.0, 501)
    d = np.interp(t, [0, 5, 10, 15, 20, 25], [0, 5e-3, 0, 0, 4e-3, 0])
    f = 1e3 * d
    squeeze = [mesh.nodes * [1.0, 1.0 - k] for k in (0.25, 0.0, 0.0, 0.2, 0.05)]
    names = ["step1_move", "step2_move", "step3_hold", "step4_move", "step5_move"]
    return Results(
        nodes=mesh.nodes, triangles=mesh.triangles, time=t, plate_force=f,
        output_time=np.array([0.0]), displacement=np.zeros((0, mesh.n_nodes, 2)),
        initial_shape=mesh.nodes, held_shape=squeeze[-1], final_shape=squeeze[-1],
        protocol={"kind": "schedule", "plate_width": 0.02, "plate_center": 0.03,
                  "phase_names": names, "phase_kinds": ["down", "up", "hold", "down", "up"],
                  "phase_end_times": np.array([5.0, 10.0, 15.0, 20.0, 25.0])},
        experiment_time=t if measured else None,
        experiment_force=f + 0.01 * np.sin(t) if measured else None,
        experiment_distance=d if measured else None, plate_position=d,
        phase_shapes=dict(zip(names, squeeze, strict=True)))


@pytest.fixture
def drawn(monkeypatch):
    """Every figure's axes as it is saved, by file name."""
    figs = {}
    real = rheosim.commands.plots._save

    def spy(fig, path):
        figs[Path(path).name] = fig
        return real(fig, path)

    monkeypatch.setattr(rheosim.commands.plots, "_save", spy)
    return figs


def test_schedule_plots_residuals_force_distance_and_matching_legend(tmp_path, drawn):
    paths = write_plots(tmp_path, _schedule_results())
    assert {p.name for p in paths} == {"force.png", "shapes.png", "mesh.png",
                                       "force_distance.png"}
    force = drawn["force.png"]
    labels = [ax.get_ylabel() for ax in force.axes]
    assert labels == ["plate force F (N)", "meas. − sim. (N)", "plate travel d (mm)"]
    residual = force.axes[1].get_lines()[0].get_xydata()[:, 1]
    np.testing.assert_allclose(residual, 0.01 * np.sin(np.linspace(0, 25, 501))[::1], atol=1e-12)
    # the simulated position has the colour of the legend's "FE simulation" line
    sim_lines = [ln for ax in force.axes for ln in ax.get_lines()
                 if ln.get_linestyle() == "-" and len(ln.get_xdata()) > 2]
    assert all(mcolors.same_color(ln.get_color(), SIMULATED) for ln in sim_lines)
    legend = force.legends[0]
    assert [t.get_text() for t in legend.get_texts()] == ["experiment", "FE simulation"]
    fd = drawn["force_distance.png"].axes[0]
    assert fd.get_xlabel() == "plate travel d (mm, down)"


def test_shapes_tell_most_compressed_held_and_final_apart(tmp_path, drawn):
    res = _schedule_results()
    label, shape = most_compressed(res)
    assert "end of step1_move" in label and "d = 5 mm" in label   # deeper than step4 (4 mm)
    np.testing.assert_allclose(shape, res.phase_shapes["step1_move"])
    write_plots(tmp_path, res)
    legend = [t.get_text() for t in drawn["shapes.png"].legends[0].get_texts()]
    assert legend[0] == "initial" and legend[-1] == "final"
    assert legend[1].startswith("most compressed")
    assert not any(t.startswith("held") for t in legend)  # no release: held is the final shape


def test_no_residual_panel_without_data_and_200_dpi(tmp_path, drawn):
    paths = write_plots(tmp_path, _schedule_results(measured=False))
    assert len(drawn["force.png"].axes) == 2
    from PIL import Image

    for p in paths:  # one style: every PNG at DPI (the pHYs chunk matplotlib writes)
        with Image.open(p) as img:
            assert img.info["dpi"] == pytest.approx((DPI, DPI), abs=0.01), p.name


def test_most_compressed_of_a_path_that_ends_above_the_top() -> None:
    """A {file: ...} path is one phase: its end, the plate lifted clear of the top, is not the
    most compressed shape (the deepest stored frame is, or none); phase ends near the deepest
    point are; no plate, none."""
    from types import SimpleNamespace

    shape = np.zeros((3, 2))
    res = SimpleNamespace(plate_position=np.array([0.0, 0.003, -0.0005, np.nan]),
                          time=np.array([0.0, 1.0, 2.0, 3.0]),
                          phase_shapes={"step1_file": shape, "step2_release": shape},
                          protocol={"phase_end_times": [2.0, 3.0]}, displacement=None,
                          nodes=shape, output_time=np.array([0.0, 1.0, 2.0]))
    assert most_compressed(res) is None
    res.displacement = np.stack([shape, shape + 1.0, shape + 2.0])
    label, got = most_compressed(res)
    assert "t = 1 s" in label and "d = 3 mm" in label and np.all(got == 1.0)
    res.protocol = {"phase_end_times": [1.0, 3.0]}
    label, got = most_compressed(res)
    assert "step1_file" in label and got is shape
    res.plate_position = None
    assert most_compressed(res) is None
