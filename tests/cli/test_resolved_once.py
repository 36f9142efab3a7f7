"""One resolved run per command (issue 19 §7): the markers are projected onto the body once.

Each fit step (the position check when the data are read, the shape fit, the FE self-check of a
force fit, the report's plots and marker errors) uses the projection made once; this counts the
calls of :func:`rheosim.fit.markers.project_markers` through every module that reaches it.
"""

from __future__ import annotations

import pytest

import rheosim.fit.markers as markers_module
from rheosim.fit import selfcheck, shape

from .conftest import CLAY, TINY, invoke


@pytest.fixture
def projections(monkeypatch) -> list[int]:
    """Count project_markers calls wherever they are made (the module and its importers)."""
    calls: list[int] = []
    original = markers_module.project_markers

    def counting(mesh, initial):
        calls.append(len(initial))
        return original(mesh, initial)

    for module in (markers_module, shape, selfcheck):
        monkeypatch.setattr(module, "project_markers", counting)
    return calls


def test_each_command_projects_the_markers_once(tmp_path, projections) -> None:
    code, err = invoke(["fit-shape", CLAY, "-o", tmp_path / "shape.yaml", *TINY,
                        "--accept-poor"])  # 8 × 4: a poor γ
    assert code == 0, err
    assert projections == [37]  # the sample's 37 outline markers, once
    projections.clear()
    code, err = invoke(["fit-force", CLAY, "-o", tmp_path / "force.yaml", "--shape-fit",
                        tmp_path / "shape.yaml", "--free", *TINY])
    assert code == 0, err
    assert projections == [37]  # read and checked; the FE self-check reuses it
    projections.clear()
    code, err = invoke(["simulate", CLAY, "-o", tmp_path / "r.h5", "--material",
                        tmp_path / "force.yaml", *TINY])
    assert code == 0, err
    projections.clear()
    code, err = invoke(["report", tmp_path / "r.h5", tmp_path / "shape.yaml",
                        tmp_path / "force.yaml", "-o", tmp_path / "rep", "-q"])
    assert code == 0, err
    assert projections == [37]  # the shapes plot and the marker errors share one
