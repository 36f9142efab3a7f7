"""Fits on data without any mesh error: continuum constants, marker projection, coverage.

The data come from ``tests/fit/continuum_data.py``: the plate force and boundary markers of the
continuum limit, taken from reference fields computed on a mesh family 4-16 × finer than the
fits' meshes and extrapolated (``scripts/make_continuum_reference.py``). Noise as in a lab: 1 %
of the peak force, 20 µm on every photographed marker coordinate (about half of the outline
markers land outside the body).
"""

from __future__ import annotations

import numpy as np
import pytest

from rheosim.errors import MarkerOutsideError
from rheosim.fe.extrapolate import (
    RefinementLevels,
    extrapolation_uncertainty,
    observed_order,
    richardson,
)
from rheosim.fit.force import fit_force
from rheosim.fit.markers import MarkerData, project_markers
from rheosim.fit.options import FitOptions, ForceErrors, ShapeOptions
from rheosim.fit.shape import fit_shape
from rheosim.physics.models import ParallelModel

from .continuum_data import CLAY, PROTOCOL, experiment, reference

SWEETS_LINEAR = ParallelModel(E=(1.0553e4, 3.7340e4), c=(1.3212e7, 1.1602e5))  # Table I set 1
CASES = [("clay", CLAY), ("gel42", CLAY), ("sweets", SWEETS_LINEAR), ("offset_slip", CLAY)]


def test_richardson_is_exact_for_the_two_term_expansion():
    h = np.array([1.0, 0.5, 0.25])
    q = 3.0 + 0.7 * h - 2.1 * h**2
    assert richardson(q) == pytest.approx(3.0, abs=1e-14)
    # first-order estimate keeps the h² term: 3 × its distance is the reported uncertainty
    assert extrapolation_uncertainty(q) == pytest.approx(3 * abs(3.0 - (2 * q[2] - q[1])),
                                                         rel=1e-12)
    assert observed_order(3.0 + 0.7 * h) == pytest.approx(1.0, abs=1e-12)
    with pytest.raises(ValueError, match="levels"):
        richardson(q[:2])


@pytest.mark.parametrize("name", [c[0] for c in CASES])
def test_extrapolated_g_matches_the_fine_reference_within_its_uncertainty(name):
    """40 × 20 (and 30 × 10): the given mesh is 2-6 % stiff; the extrapolation is within
    its reported uncertainty of the independent 4× finer reference (whose own uncertainty is
    added)."""
    ref = reference(name)
    for nx, ny in [(40, 20), (30, 10)]:
        cp = RefinementLevels.build(ref.quasi(nx, ny)).push(ref.poisson, ref.points)
        assert abs(cp.g_levels[0] / ref.g - 1) > 0.01
        assert abs(cp.g - ref.g) <= (cp.g_uncertainty + ref.g_uncertainty) / 3  # SAFETY = 3
        assert abs(cp.g / ref.g - 1) < 0.003


@pytest.fixture(scope="module", params=CASES, ids=[c[0] for c in CASES])
def fitted(request):
    name, model = request.param
    ref = reference(name)
    quasi = ref.quasi(40, 20)
    levels = RefinementLevels.build(quasi)
    out = []
    for seed in range(3):
        ex = experiment(ref, model, np.random.default_rng(seed))
        shape = fit_shape(quasi, ex.markers, ex.time, ex.force, PROTOCOL,
                          ShapeOptions(levels=levels), recovery_model=model)
        ff = fit_force(ex.time, ex.force, shape.g, PROTOCOL,
                       options=FitOptions(n_layers=2, n_starts=8), shape=shape,
                       errors=ForceErrors(g_se=shape.g_se))
        out.append((shape, ff))
    return ref, model, out


def test_continuum_fit_meets_the_targets_on_a_40_by_20_mesh(fitted):
    """γ within 0.005, Σc within 2 %, every E_i and c_i within max(1 %, 3 × the Cramér-Rao
    limit) — the force fit's delta-method SE at the optimum is that limit for Gaussian noise."""
    ref, model, fits = fitted
    truth = np.array([*model.E, *model.c])
    for shape, ff in fits:
        assert abs(shape.poisson - ref.poisson) < 0.005
        # Σc within 2 % (or 3 SE where the residual shape is tiny against the marker noise)
        assert abs(shape.viscosity_sum / sum(model.c) - 1) < max(
            0.02, 3 * shape.viscosity_sum_se / shape.viscosity_sum)
        tol = np.maximum(0.01 * truth, 3 * np.asarray(ff.standard_errors))
        assert np.all(np.abs(ff.values - truth) <= tol), (ff.values / truth - 1)
        assert shape.mesh == "continuum" and shape.g_mesh_se / shape.g < 0.005
        assert shape.n_projected > 0  # about half the outline markers are outside


def test_as_given_mesh_keeps_the_fe_model_constants():
    """fit.mesh: as-given reproduces the mesh-specific constants: moduli low by g's mesh error."""
    ref = reference("clay")
    quasi = ref.quasi(40, 20)
    ex = experiment(ref, CLAY, np.random.default_rng(7), force_noise=0.0, marker_noise=0.0)
    given = fit_shape(quasi, ex.markers, ex.time, ex.force, PROTOCOL, ShapeOptions(mesh="as-given"))
    cont = fit_shape(quasi, ex.markers, ex.time, ex.force, PROTOCOL)
    assert given.g == pytest.approx(quasi.plate_force_factor(given.poisson), rel=1e-12)
    assert given.g / ref.g - 1 > 0.01 and abs(cont.g / ref.g - 1) < 0.002
    ff = fit_force(ex.time, ex.force, given.g, PROTOCOL, options=FitOptions(n_layers=2))
    assert np.allclose(ff.values * given.g / ref.g, [*CLAY.E, *CLAY.c], rtol=2e-3)


def test_markers_outside_within_the_tolerance_are_projected_onto_the_outline():
    ref = reference("clay")
    quasi = ref.quasi(40, 20)
    proj = project_markers(quasi.mesh, ref.points + [[0.0, 1e-5]] * 1)
    top = ref.points[:, 1] == ref.height
    assert np.all(proj.distance[top] == pytest.approx(1e-5, rel=1e-9))
    assert np.allclose(proj.points[top], ref.points[top], atol=1e-15)
    assert np.all(proj.distance[~top] == 0.0)


def test_a_marker_beyond_the_tolerance_is_refused_with_its_distance():
    ref = reference("clay")
    quasi = ref.quasi(40, 20)
    ex = experiment(ref, CLAY, np.random.default_rng(3))
    ini = ex.markers.initial.copy()
    ini[4, 1] = ref.height + 3e-4  # 0.3 mm above the top surface: 15 σ, not noise
    bad = MarkerData(ini, ex.markers.held, ex.markers.final, ex.markers.final_time)
    with pytest.raises(MarkerOutsideError, match=r"marker 5 lies 0.000\d+ m outside") as err:
        fit_shape(quasi, bad, ex.time, ex.force, PROTOCOL, ShapeOptions(mesh="as-given-unchecked"))
    assert err.value.index == 4 and err.value.distance == pytest.approx(3e-4, rel=0.2)
    assert 4 * 20e-6 < err.value.tolerance < 7 * 20e-6  # 5 σ̂, σ̂ from the held residuals
    # an explicit tolerance decides instead of the noise estimate
    fit = fit_shape(quasi, bad, ex.time, ex.force, PROTOCOL,
                    ShapeOptions(mesh="as-given-unchecked", marker_tolerance=1e-3))
    assert fit.marker_tolerance == 1e-3 and fit.max_projection_distance > 2e-4
    assert any("projected" in w for w in fit.warnings)  # far against the marker noise
    with pytest.raises(MarkerOutsideError, match="experiment.marker_tolerance"):
        fit_shape(quasi, bad, ex.time, ex.force, PROTOCOL,
                  ShapeOptions(mesh="as-given-unchecked", marker_tolerance=1e-4))


def test_noise_estimate_and_no_warning_on_ordinary_boundary_noise():
    ref = reference("sweets")
    quasi = ref.quasi(40, 20)
    ex = experiment(ref, SWEETS_LINEAR, np.random.default_rng(11))
    fit = fit_shape(quasi, ex.markers, ex.time, ex.force, PROTOCOL)
    assert fit.marker_noise == pytest.approx(20e-6, rel=0.35)
    assert 10 <= fit.n_projected <= 30 and fit.max_projection_distance < 3.5 * 20e-6
    assert not any("projected" in w for w in fit.warnings)


def test_reported_intervals_cover_the_truth_over_50_noise_draws():
    """95 % intervals (statistical SE and mesh uncertainty combined) of γ, Σc, E_i, c_i cover
    the continuum truth in ≥ 88 % of 50 draws (binomial 5th percentile of 95 % coverage is
    90 %; 88 % allows the one-sidedness of the small mesh bias) on a 30 × 10 mesh, where the
    mesh error of g is 5 %: without the extrapolation no interval would cover."""
    ref = reference("gel42")
    quasi = ref.quasi(30, 10)
    levels = RefinementLevels.build(quasi)
    truth = np.array([*CLAY.E, *CLAY.c])
    hits = {"γ": 0, "Σc": 0, "θ": np.zeros(4)}
    n = 50
    for seed in range(n):
        ex = experiment(ref, CLAY, np.random.default_rng(1000 + seed))
        shape = fit_shape(quasi, ex.markers, ex.time, ex.force, PROTOCOL,
                          ShapeOptions(levels=levels), recovery_model=CLAY)
        lo, hi = shape.interval("poisson")
        hits["γ"] += lo <= ref.poisson <= hi
        lo, hi = shape.interval("viscosity_sum")
        hits["Σc"] += lo <= sum(CLAY.c) <= hi
        ff = fit_force(ex.time, ex.force, shape.g, PROTOCOL,
                       options=FitOptions(n_layers=2, n_starts=4), shape=shape,
                       errors=ForceErrors(g_se=shape.g_se))
        hits["θ"] += (ff.ci95_low <= truth) & (truth <= ff.ci95_high)
    assert hits["γ"] >= 0.88 * n and hits["Σc"] >= 0.88 * n, hits
    assert np.all(hits["θ"] >= 0.88 * n), hits
