"""Tests of rheosim.physics.finite_strain_reference, the ODE reference for uniaxial compression.

Its agreement with the stepped material update (orders 1 and 2) is in test_finite_strain.py;
here: its small-strain limit against Eq. 29 in closed form, the plane-stress/axisymmetric
identity, relaxation to the equilibrium spring, Mooney–Rivlin's stiffening and input errors.
"""

from __future__ import annotations

import numpy as np
import pytest

from rheosim.errors import ModelError
from rheosim.physics import finite_strain as fs
from rheosim.physics import finite_strain_reference as ref
from rheosim.physics.models import ParallelModel

MODEL = ParallelModel(E=(1.0e4, 3.0e4), c=(1.0e4, 3.0e5), dashpot=2.0e3, spring=5.0e3)
GAMMA = 0.3


def _linear_uniaxial(model, gamma, kind, rate, t):
    """Eq. 29 under a constant axial strain rate with the lateral faces free, closed form.

    With one Poisson ratio for every layer the lateral strain is −ν_eff ε at all times and the
    axial stress is M Σ c_i ε̇ (1 − e^{−r_i t}) + M E_s ε + M c_d ε̇, with M = 1 (uniaxial stress:
    axisymmetric/3D) or 1/(1 − γ²) (plane strain, ε_zz = 0, ν_eff = γ/(1 − γ))."""
    M = 1.0 / (1.0 - gamma**2) if kind == "plane-strain" else 1.0
    E, c = np.asarray(model.E), np.asarray(model.c)
    layers = np.sum(c[:, None] * rate * (1 - np.exp(-(E / c)[:, None] * t[None, :])), axis=0)
    return M * (layers + model.spring * rate * t + model.dashpot * rate)


@pytest.mark.parametrize("kind", ["plane-strain", "axisymmetric"])
def test_small_strain_limit_is_eq29_in_closed_form(kind):
    """Axial strain ramps ε = a t/τ for 1 s at a = 1e-5, 1e-4, 1e-3: the nominal stress equals
    Eq. 29's closed form within 3a of the peak and the difference scales like a (observed slope
    1.00, asserted [0.9, 1.1]); the lateral stretch is 1 − ν_eff ε to O(a²)."""
    law = fs.FiniteLaw(MODEL, GAMMA)
    times = np.linspace(0.0, 1.0, 11)
    rel = []
    for a in (1e-5, 1e-4, 1e-3):
        curve = ref.uniaxial_compression(law, kind, lambda t, a=a: 1.0 - a * t, times,
                                         lambda t, a=a: -a)
        lin = _linear_uniaxial(MODEL, GAMMA, kind, -a, times)
        rel.append(np.max(np.abs(curve.P_yy - lin)) / np.max(np.abs(lin)))
        nu = GAMMA / (1 - GAMMA) if kind == "plane-strain" else GAMMA
        np.testing.assert_allclose(curve.stretch_x, 1 + nu * a * times, atol=3 * a * a)
        assert np.all(curve.stretch_z == 1.0) if kind == "plane-strain" else True
    rel = np.array(rel)
    assert np.all(rel < 3 * np.array([1e-5, 1e-4, 1e-3])), rel
    slope = np.polyfit(np.log([1e-5, 1e-4, 1e-3]), np.log(rel), 1)[0]
    assert 0.9 <= slope <= 1.1, (rel, slope)


@pytest.mark.parametrize("dashpot", [0.0, 2.0e3])
def test_plane_stress_is_the_axisymmetric_uniaxial_state(dashpot):
    """A homogeneous plane-stress compression (σ_xx = σ_zz = 0 solved as a 2D system) is the
    3D uniaxial stress state: same λ_x = λ_z and P_yy to the ODE tolerance (1e-8 relative)."""
    law = fs.FiniteLaw(ParallelModel(E=MODEL.E, c=MODEL.c, dashpot=dashpot, spring=MODEL.spring),
                       GAMMA, fs.Stiffening("mooney-rivlin", 0.3))
    times = np.array([0.0, 1.0, 2.0])

    def stretch(t):
        return 1.0 - 0.25 * t

    a = ref.uniaxial_compression(law, "axisymmetric", stretch, times, lambda t: -0.25)
    b = ref.uniaxial_compression(law, "plane-stress", stretch, times, lambda t: -0.25)
    np.testing.assert_allclose(b.P_yy, a.P_yy, rtol=1e-8, atol=1e-8 * np.max(np.abs(a.P_yy)))
    np.testing.assert_allclose(b.stretch_x, a.stretch_x, rtol=1e-9)
    np.testing.assert_allclose(b.stretch_z, b.stretch_x, rtol=1e-9)
    assert b.stretch_y[-1] == pytest.approx(0.5)
    np.testing.assert_allclose(b.sigma_yy, b.stretch_y * b.P_yy / (b.stretch_x**2 * b.stretch_y))


def test_a_long_hold_relaxes_to_the_equilibrium_spring():
    """Ramp to λ_y = 0.6 in 1 s, hold 200 s: every Maxwell branch relaxes, so P_yy tends to that
    of the spring alone at λ_y = 0.6 (a law without branches). The slowest mode is not τ = 1 s
    but the lateral creep that finite strain couples in (free lateral faces, retardation time
    ~ τ (E_s + ΣE)/E_s = 9 s: after a 40 s hold the difference was still 2.3e-5); after 200 s it
    is ~e^{−22}, so 1e-7 relative (the ODE tolerance)."""
    model = ParallelModel(E=(1e4, 3e4), c=(1e4, 3e4), spring=5e3)
    law = fs.FiniteLaw(model, GAMMA)
    spring_only = fs.FiniteLaw(ParallelModel(E=(), c=(), spring=5e3), GAMMA)

    def stretch(t):
        return 1.0 - 0.4 * min(t, 1.0)

    curve = ref.uniaxial_compression(law, "axisymmetric", stretch, [0.0, 1.0, 201.0],
                                     lambda t: -0.4 if t < 1.0 else 0.0, breaks=[1.0])
    eq = ref.uniaxial_compression(spring_only, "axisymmetric", stretch, [0.0, 1.0, 201.0],
                                  lambda t: -0.4 if t < 1.0 else 0.0, breaks=[1.0])
    assert abs(curve.P_yy[1]) > 2 * abs(eq.P_yy[1])            # the branches carried stress
    assert curve.P_yy[-1] == pytest.approx(eq.P_yy[-1], rel=1e-7)
    assert curve.stretch_x[-1] == pytest.approx(eq.stretch_x[-1], rel=1e-8)


def test_mooney_rivlin_stiffens_in_compression_and_softens_in_tension():
    """Elastic spring only, 3D uniaxial: at λ = 0.5 the Mooney–Rivlin (w = 0.5) nominal stress
    exceeds the neo-Hookean's in magnitude; at λ = 1.5 it is below; at λ = 0.999 they agree to
    O(strain²) (same E, γ)."""
    def curve(w, lam_end):
        st = fs.Stiffening("mooney-rivlin", w) if w else fs.Stiffening()
        law = fs.FiniteLaw(ParallelModel(E=(), c=(), spring=1e4), GAMMA, st)
        return ref.uniaxial_compression(law, "axisymmetric", lambda t: 1 + (lam_end - 1) * t,
                                        [0.0, 1.0]).P_yy[-1]
    assert abs(curve(0.5, 0.5)) > 1.2 * abs(curve(0.0, 0.5))
    assert abs(curve(0.5, 1.5)) < 0.95 * abs(curve(0.0, 1.5))
    assert curve(0.5, 0.999) == pytest.approx(curve(0.0, 0.999), rel=3e-3)


def test_default_stretch_rate_is_the_complex_step_derivative():
    law = fs.FiniteLaw(MODEL, GAMMA)
    times = np.linspace(0.0, 1.0, 5)

    def stretch(t):
        return 1.0 - 0.3 * t * t

    a = ref.uniaxial_compression(law, "plane-strain", stretch, times, lambda t: -0.6 * t)
    b = ref.uniaxial_compression(law, "plane-strain", stretch, times)
    np.testing.assert_allclose(b.P_yy, a.P_yy, rtol=1e-12)


@pytest.mark.parametrize("kwargs, word", [
    ({"section": "shell"}, "section"),
    ({"stretch": lambda t: 0.9}, "stretch"),
    ({"times": [0.0, 0.0, 1.0]}, "times"),
])
def test_invalid_input_is_a_model_error(kwargs, word):
    args = {"law": fs.FiniteLaw(MODEL, GAMMA), "section": "plane-strain",
            "stretch": lambda t: 1.0 - 0.1 * t, "times": [0.0, 1.0]}
    args.update(kwargs)
    with pytest.raises(ModelError, match=word):
        ref.uniaxial_compression(**args)
