"""Shape fit on markers generated from the quasi-static fields (the FE-simulated data are in
test_recovery_fe.py): γ recovery, curvature SE honesty, Σc and the finite-time correction."""

import numpy as np
import pytest

from rheosim.errors import DataError, FitError
from rheosim.fe.body import Body
from rheosim.fe.mesh import rectangle_mesh
from rheosim.fe.protocol import push_hold_release
from rheosim.fe.quasistatic import QuasiStatic, residual_scale
from rheosim.fit.force import surrogate_force
from rheosim.fit.markers import MarkerData, marker_operator
from rheosim.fit.options import ShapeOptions
from rheosim.fit.shape import correct_viscosity_sum, fit_shape, force_integral, recovery_fraction
from rheosim.physics.models import ParallelModel
from rheosim.physics.ramp_hold import recovery_strain

V, T_P, T_H = 1e-3, 5.0, 60.0
PROTOCOL = push_hold_release(V, T_P, T_H, 1.0, 1.0, 0.5)  # the fits read V, t_p, t_h
MODEL = ParallelModel(E=(1.5e4, 4e4), c=(3e5, 4e4))
GAMMA = 0.33
MESH = rectangle_mesh(0.06, 0.02, 24, 8)
QS = QuasiStatic.build(Body(MESH, 0.03, 1000.0), 0.02, 0.03)


def marker_points():
    xs = np.linspace(0.002, 0.058, 12)
    ys = np.linspace(0.002, 0.018, 5)
    return np.vstack([np.column_stack([xs, np.full(12, 0.0199)]),
                      np.column_stack([xs, np.full(12, 0.01)]),
                      np.column_stack([np.full(5, 0.0004), ys]),
                      np.column_stack([np.full(5, 0.0596), ys])])


PTS = marker_points()
W = marker_operator(MESH, PTS)
VHAT = W @ QS.push_velocity(GAMMA, 1.0)
G = QS.plate_force_factor(GAMMA)
TIME = np.linspace(0.0, T_P + T_H, 1301)
FORCE = surrogate_force(MODEL, TIME, G, V, T_P)


def data(rng, noise=20e-6, final_depth=None, final_time=None):
    s = residual_scale(MODEL, V, T_P, T_H) if final_depth is None else final_depth
    e = [noise * rng.standard_normal(PTS.shape) for _ in range(3)]
    return MarkerData(PTS + e[0], PTS + V * T_P * VHAT + e[1], PTS + s * VHAT + e[2], final_time)


def test_noise_free_markers_give_gamma_and_sum_exactly():
    fit = fit_shape(QS, data(np.random.default_rng(0), 0.0), TIME, FORCE, PROTOCOL,
                    ShapeOptions(mesh="as-given"))
    assert fit.poisson == pytest.approx(GAMMA, abs=1e-4)  # xatol 1e-5 + flat objective
    # Σc: trapezoid ∫F dt on 1301 samples (error ~1e-5 relative) limits the agreement.
    assert fit.viscosity_sum == pytest.approx(MODEL.viscosity_sum, rel=1e-4)
    assert fit.held_rms < 1e-7 and fit.final_rms < 1e-7


def test_gamma_standard_error_is_honest_over_noise_draws():
    # 30 draws: the sample SD of γ̂ has ~13% relative sampling error; allow 30% (brief).
    rng = np.random.default_rng(42)
    fits = [fit_shape(QS, data(rng), TIME, FORCE, PROTOCOL,
                      ShapeOptions(mesh="as-given")) for _ in range(30)]
    g = np.array([f.poisson for f in fits])
    se = np.mean([f.poisson_se for f in fits])
    assert np.std(g, ddof=1) == pytest.approx(se, rel=0.3)
    assert abs(g.mean() - GAMMA) < 3 * se / np.sqrt(len(g)) + 1e-4
    s = np.array([f.viscosity_sum for f in fits])
    assert np.std(s, ddof=1) == pytest.approx(np.mean([f.viscosity_sum_se for f in fits]), rel=0.3)


def test_finite_time_correction_uses_the_recovery_curve():
    # The final shape is "measured" 2 s after release, 1.5% short of its limit.
    s10 = float(recovery_strain(MODEL, V, T_P, T_H, 2.0))
    md = data(np.random.default_rng(1), 0.0, final_depth=s10, final_time=2.0)
    raw = fit_shape(QS, md, TIME, FORCE, PROTOCOL, ShapeOptions(mesh="as-given"))
    assert raw.viscosity_sum / MODEL.viscosity_sum - 1 < -0.01  # uncorrected: biased low
    fixed = correct_viscosity_sum(raw, MODEL, PROTOCOL)
    assert fixed.viscosity_sum == pytest.approx(MODEL.viscosity_sum, rel=1e-4)
    kappa = recovery_fraction(MODEL, T_P, T_H, 2.0)
    assert fixed.recovery_fraction == pytest.approx(kappa)
    assert fixed.correction == pytest.approx(fixed.viscosity_sum / raw.viscosity_sum - 1)
    same = fit_shape(QS, md, TIME, FORCE, PROTOCOL, ShapeOptions(mesh="as-given"),
                     recovery_model=MODEL)
    assert same.viscosity_sum == pytest.approx(fixed.viscosity_sum, rel=1e-12)
    assert set(same.to_dict()) >= {"poisson", "poisson_se", "viscosity_sum", "correction"}


def test_force_integral_and_errors():
    t = np.linspace(0.5, 10.0, 20)
    assert force_integral(t, 2 * t, 10.0) == pytest.approx(100.0)  # F(0)=0 prepended: exact
    with pytest.raises(DataError, match="cover"):
        force_integral(t, t, 20.0)
    md = data(np.random.default_rng(2), 0.0, final_depth=-1e-4)
    with pytest.raises(FitError, match="no residual"):
        fit_shape(QS, md, TIME, FORCE, PROTOCOL, ShapeOptions(mesh="as-given"))
    with pytest.raises(FitError, match="poisson_bounds"):
        fit_shape(QS, data(np.random.default_rng(2)), TIME, FORCE, PROTOCOL,
                  ShapeOptions(poisson_bounds=(0.2, 0.6), mesh="as-given"))


def test_force_integral_standard_error_matches_monte_carlo():
    # Smooth signal with kinks (Eqs. 31-32) + white noise: the second-difference noise estimate
    # and Σw² must reproduce the Monte-Carlo spread of ∫F dt (200 draws: ±10% sampling; 20%).
    rng = np.random.default_rng(8)
    sigma = 0.01 * FORCE.max()
    vals, ses = [], []
    for _ in range(200):
        v, se = force_integral(TIME, FORCE + sigma * rng.standard_normal(TIME.size), T_P + T_H,
                               return_se=True)
        vals.append(v)
        ses.append(se)
    assert np.std(vals, ddof=1) == pytest.approx(np.mean(ses), rel=0.2)
