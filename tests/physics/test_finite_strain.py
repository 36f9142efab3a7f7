"""Tests of rheosim.physics.finite_strain: the finite-strain parallel model at a material point.

Finite differences use central differences with step h = 1e-6 on O(1) deformation gradients:
truncation O(h²) ~ 1e-12 and round-off ~ ε/h ~ 1e-10 relative, so the 1e-6 tolerance of the
brief leaves four orders of margin while a wrong term (O(1) relative) cannot pass.
"""

from __future__ import annotations

import numpy as np
import pytest

from rheosim.errors import ModelError
from rheosim.physics import _finite_kernels as kern
from rheosim.physics import finite_strain as fs
from rheosim.physics._finite_update import _Stack
from rheosim.physics.models import ParallelModel

MODEL = ParallelModel(E=(1.0e4, 3.0e4), c=(1.0e4, 3.0e5), dashpot=2.0e3, spring=5.0e3)
LAWS = {
    "neo-hookean": fs.FiniteLaw(MODEL, 0.3),
    "mooney-rivlin": fs.FiniteLaw(MODEL, 0.3, fs.Stiffening("mooney-rivlin", 0.4)),
}
H = 1e-6
TOL = 1e-6


def _rotation(theta):
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def _as_f(F2, fzz):
    return np.stack([F2[:, 0, 0], F2[:, 0, 1], F2[:, 1, 0], F2[:, 1, 1], fzz], axis=1)


def _path(rng, n, far: bool):
    """A straining path t ∈ [0, 1] ↦ f(t) from I to a random F: near I (|F − I| ~ 0.05) or far
    (50 % compression in y, bulging in x, shear, a rotation up to 2π and a hoop stretch)."""
    if far:
        U = np.zeros((n, 2, 2))
        U[:, 0, 0] = 1.3 + 0.1 * rng.random(n)
        U[:, 1, 1] = 0.5 + 0.05 * rng.random(n)
        U[:, 0, 1] = U[:, 1, 0] = 0.1 * rng.standard_normal(n)
        theta = rng.uniform(0, 2 * np.pi, n)
        fzz = 1.2 + 0.1 * rng.random(n)
    else:
        U = np.eye(2) + 0.05 * rng.standard_normal((n, 2, 2))
        theta = np.zeros(n)
        fzz = 1.0 + 0.05 * rng.standard_normal(n)

    def f_at(t):
        R = np.stack([_rotation(a) for a in t * theta])
        return _as_f(np.einsum("nij,njk->nik", R, np.eye(2) + t * (U - np.eye(2))),
                     1.0 + t * (fzz - 1.0))
    return f_at


def _history(law, f_at, steps=4, beta=0.3):
    """A state reached along f_at in backward-Euler steps (a non-trivial C_v⁻¹ and E_d)."""
    s = fs.initial_state(law, len(f_at(0.0)))
    for k in range(1, steps + 1):
        s = fs.respond(law, f_at(k / steps), s, beta).state
    return s


def _near(rng, law, n, far):
    """(f, s_pred): a predictor from a history to F_end and f a perturbation of F_end."""
    f_at = _path(rng, n, far)
    pred = _history(law, f_at)
    return f_at(1.0) + 0.02 * rng.standard_normal((n, 5)), pred


def _central(fun, x, h=H):
    """Central-difference Jacobian of fun (returns a tuple of (n, ...) arrays) w.r.t. x (n, m):
    each output gets a trailing axis of length m."""
    cols = []
    for j in range(x.shape[1]):
        xp, xm = x.copy(), x.copy()
        xp[:, j] += h
        xm[:, j] -= h
        cols.append([(a - b) / (2 * h) for a, b in zip(fun(xp), fun(xm), strict=True)])
    return [np.stack([c[i] for c in cols], axis=-1) for i in range(len(cols[0]))]


def _rel(a, b):
    return np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300)


@pytest.mark.parametrize("name", list(LAWS))
@pytest.mark.parametrize("far", [False, True])
@pytest.mark.parametrize("beta", [0.0, 0.2, 50.0])
def test_tangent_and_sensitivity_blocks_match_finite_differences(name, far, beta):
    law = LAWS[name]
    rng = np.random.default_rng(1)
    f, pred = _near(rng, law, 8, far)
    r = fs.respond(law, f, pred, beta, sensitivities=True)
    A_fd, ds_df_fd = _central(lambda g: (fs.respond(law, g, pred, beta).P,
                                         fs.respond(law, g, pred, beta).state), f)
    dP_fd, ds_dp_fd = _central(lambda s: (fs.respond(law, f, s, beta).P,
                                          fs.respond(law, f, s, beta).state), pred)
    assert _rel(r.A, A_fd) < TOL
    assert _rel(r.dP_dpred, dP_fd) < TOL
    assert _rel(r.dstate_dpred, ds_dp_fd) < TOL
    if beta == 0.0:
        # state frozen: it does not depend on f, and equals s_pred
        assert np.all(r.dstate_df == 0.0) and np.max(np.abs(ds_df_fd)) < 1e-9
        np.testing.assert_array_equal(r.state, pred)
    else:
        assert _rel(r.dstate_df, ds_df_fd) < TOL
    # without sensitivities the same P, A and state, and no blocks
    r0 = fs.respond(law, f, pred, beta)
    np.testing.assert_array_equal(r0.P, r.P)
    assert r0.dP_dpred is None and r0.dstate_df is None and r0.dstate_dpred is None


@pytest.mark.parametrize("name", list(LAWS))
@pytest.mark.parametrize("beta", [0.0, 0.2])
def test_parameter_sensitivity_matches_finite_differences(name, beta):
    law = LAWS[name]
    rng = np.random.default_rng(2)
    f, pred = _near(rng, law, 6, True)
    r = fs.respond(law, f, pred, beta)
    dP, ds = fs.parameter_sensitivity(law, f, pred, beta, r)
    names = fs.parameter_names(law)
    assert names[:4] == ("E_1", "c_1", "E_2", "c_2") and names[4:6] == ("spring", "dashpot")
    assert (names[6:] == ("w",)) == (name == "mooney-rivlin")
    base = {"E": list(MODEL.E), "c": list(MODEL.c), "spring": MODEL.spring,
            "dashpot": MODEL.dashpot, "w": law.stiffening.w}

    def law_with(j, delta):
        p = {k: (list(v) if isinstance(v, list) else v) for k, v in base.items()}
        key = names[j]
        if key.startswith(("E_", "c_")):
            p[key[0]][int(key[2:]) - 1] *= 1 + delta
        else:
            p[key] = p[key] * (1 + delta) if key != "w" else p[key] + delta
        st = fs.Stiffening("mooney-rivlin", p["w"]) if name == "mooney-rivlin" else fs.Stiffening()
        return fs.FiniteLaw(ParallelModel(E=p["E"], c=p["c"], dashpot=p["dashpot"],
                                          spring=p["spring"]), 0.3, st)

    for j, key in enumerate(names):
        scale = 1.0 if key == "w" else base[key[0]][int(key[2:]) - 1] if "_" in key else base[key]
        rp = fs.respond(law_with(j, H), f, pred, beta)
        rm = fs.respond(law_with(j, -H), f, pred, beta)
        dP_fd = (rp.P - rm.P) / (2 * H * scale)
        ds_fd = (rp.state - rm.state) / (2 * H * scale)
        assert _rel(dP[..., j], dP_fd) < TOL, key
        if np.max(np.abs(ds_fd)) > 0:
            assert np.max(np.abs(ds[..., j] - ds_fd)) <= TOL * max(np.max(np.abs(ds_fd)), 1e-8), key
        else:
            assert np.all(ds[..., j] == 0.0), key


@pytest.mark.parametrize("name", list(LAWS))
@pytest.mark.parametrize("beta", [0.0, 0.2])
def test_plane_stress_solves_pzz_and_condenses_consistently(name, beta):
    law = LAWS[name]
    rng = np.random.default_rng(3)
    f, pred = _near(rng, law, 6, True)
    f_in = f[:, :4]
    r, fzz = fs.plane_stress_response(law, f_in, pred, beta, sensitivities=True)
    full = fs.respond(law, np.concatenate([f_in, fzz[:, None]], axis=1), pred, beta)
    # P_zz = 0 to round-off of the stress scale
    assert np.max(np.abs(full.P[:, 4])) < 1e-10 * np.max(np.abs(full.P))
    np.testing.assert_array_equal(r.P, full.P[:, :4])

    def ps(g, s=pred):
        rr, z = fs.plane_stress_response(law, g, s, beta)
        return rr.P, rr.state, z

    # a warm start (e.g. the previous Newton iterate's F_zz) reaches the same solution
    r_warm, fzz_warm = fs.plane_stress_response(law, f_in, pred, beta, fzz_guess=fzz * 1.001)
    np.testing.assert_allclose(fzz_warm, fzz, rtol=1e-13)
    np.testing.assert_allclose(r_warm.A, r.A, rtol=1e-9, atol=1e-9 * np.max(np.abs(r.A)))
    A_fd, ds_df_fd, _ = _central(ps, f_in)
    assert _rel(r.A, A_fd) < TOL
    dP_fd, ds_dp_fd, _ = _central(lambda s: ps(f_in, s), pred)
    assert _rel(r.dP_dpred, dP_fd) < TOL
    assert _rel(r.dstate_dpred, ds_dp_fd) < TOL
    if beta > 0.0:
        assert _rel(r.dstate_df, ds_df_fd) < TOL


@pytest.mark.parametrize("kwargs, word", [
    ({"poisson": 0.5}, "Poisson"), ({"poisson": -1.0}, "Poisson"), ({"poisson": np.nan}, "Poisson"),
])
def test_invalid_poisson_is_a_model_error(kwargs, word):
    with pytest.raises(ModelError, match=word):
        fs.FiniteLaw(MODEL, **kwargs)


@pytest.mark.parametrize("model_kwargs, word", [
    ({"E": (0.0,), "c": (1.0,)}, "E"), ({"E": (-1.0,), "c": (1.0,)}, "E"),
    ({"E": (1.0,), "c": (0.0,)}, "c"), ({"E": (1.0,), "c": (1.0,), "dashpot": -1.0}, "dashpot"),
    ({"E": (1.0,), "c": (1.0,), "spring": -1.0}, "spring"),
])
def test_invalid_moduli_are_model_errors(model_kwargs, word):
    with pytest.raises(ModelError, match=word):
        fs.FiniteLaw(ParallelModel(**model_kwargs), 0.3)


@pytest.mark.parametrize("law, w", [("mooney-rivlin", 1.0), ("mooney-rivlin", -0.1),
                                    ("mooney-rivlin", np.inf), ("neo-hookean", 0.2)])
def test_invalid_stiffening_is_a_model_error(law, w):
    with pytest.raises(ModelError, match="w"):
        fs.Stiffening(law, w)


def test_unknown_stiffening_law_is_a_model_error():
    with pytest.raises(ModelError, match="stiffening law"):
        fs.Stiffening("ogden-ish")


def test_dual_moduli_model_and_inverted_f_are_model_errors():
    dual = ParallelModel(E=(1.0,), c=(2.0,), alpha=(1.0,))
    with pytest.raises(ModelError, match="loading"):
        fs.FiniteLaw(dual, 0.3)
    fs.FiniteLaw(dual.loading(), 0.3)          # each phase is a plain model
    law = LAWS["neo-hookean"]
    f = np.array([[1.0, 0.0, 0.0, 1.0, 1.0], [1.0, 0.0, 0.0, -0.5, 1.0], [1.0, 0, 0, 1.0, 0.0]])
    with pytest.raises(ModelError, match="det F"):
        fs.respond(law, f, fs.initial_state(law, 3), 0.1)
    with pytest.raises(ModelError, match="beta"):
        fs.respond(law, f[:1], fs.initial_state(law, 1), -0.1)


# ---------------------------------------------------------------------------------------------
# formulation checks

@pytest.mark.parametrize("name", list(LAWS))
@pytest.mark.parametrize("far", [False, True])
def test_analytic_flow_jacobian_matches_complex_step_of_the_flow(name, far):
    """The analytic ∂h/∂b_e of the local Newton (neo-Hookean and Mooney–Rivlin) against complex
    step of the kernel h (an independent derivative: exact to round-off, so 1e-12)."""
    law = LAWS[name]
    rng = np.random.default_rng(4)
    f, pred = _near(rng, law, 5, far)
    st = _Stack(law, 5)
    F = [np.repeat(f[None, :, j], 2, axis=0) for j in range(5)]
    y = list(kern.elastic_b(F, [np.ascontiguousarray(pred[:, k:8:4].T) for k in range(4)])[1])
    h, J = st.flow_jacobian(y)
    for k in range(4):
        yc = [yy.astype(complex) for yy in y]
        yc[k] = y[k] + 1e-30j
        col = kern.flow(yc, st.mu, st.lam, st.w, st.mr, st.inv_c, st.gamma)
        for i in range(4):
            np.testing.assert_allclose(J[i][k], col[i].imag / 1e-30, rtol=1e-12,
                                       atol=1e-12 * np.max(np.abs(col[i].imag / 1e-30)))
            # round-off relative to the largest entry (the closed forms cancel differently)
            np.testing.assert_allclose(h[i], col[i].real, rtol=1e-13,
                                       atol=1e-13 * np.max(np.abs(col[i].real)))


@pytest.mark.parametrize("name", list(LAWS))
def test_updated_state_solves_the_material_cv_inverse_update(name):
    """respond solves the spatial residual F r Fᵀ; its C_v⁻¹ satisfies the brief's material form
    x − s_pred − β g(F, x) = 0 with g = −2 F⁻¹ (V⁻¹:τ_e) b_e F⁻ᵀ (written separately, kernel
    cv_rate), to round-off relative to |β g|."""
    law = LAWS[name]
    rng = np.random.default_rng(5)
    f, pred = _near(rng, law, 6, True)
    beta = 0.7
    r = fs.respond(law, f, pred, beta)
    lam1, mu1 = law.lame_per_modulus
    for i, (E, c) in enumerate(zip(MODEL.E, MODEL.c, strict=True)):
        x = [r.state[:, 4 * i + k] for k in range(4)]
        g = kern.cv_rate([f[:, j] for j in range(5)], x, mu1 * E, lam1 * E, law.stiffening.w,
                         law.stiffening.mooney_rivlin, 1.0 / c, law.poisson)
        for k in range(4):
            res = x[k] - pred[:, 4 * i + k] - beta * g[k]
            assert np.max(np.abs(res)) < 1e-12 * max(1.0, np.max(np.abs(beta * g[k])))


def test_mooney_rivlin_with_w_zero_is_the_neo_hookean():
    rng = np.random.default_rng(6)
    nh, mr0 = LAWS["neo-hookean"], fs.FiniteLaw(MODEL, 0.3, fs.Stiffening("mooney-rivlin", 0.0))
    f, pred = _near(rng, nh, 6, True)
    a, b = fs.respond(nh, f, pred, 0.3), fs.respond(mr0, f, pred, 0.3)
    np.testing.assert_allclose(b.P, a.P, rtol=1e-14, atol=1e-14 * np.max(np.abs(a.P)))
    np.testing.assert_allclose(b.A, a.A, rtol=1e-12, atol=1e-12 * np.max(np.abs(a.A)))
    np.testing.assert_allclose(b.state, a.state, rtol=1e-14, atol=1e-14)


def test_extreme_time_steps_give_frozen_and_fully_relaxed_branches():
    """β → 0⁺ tends to the elastic response with the state frozen (β = 0); β → ∞ at fixed F
    relaxes every Maxwell branch completely: b_e → 1, C_v⁻¹ → C⁻¹ = F⁻¹F⁻ᵀ, branch stress → 0."""
    law = fs.FiniteLaw(ParallelModel(E=(1.0e4, 3.0e4), c=(1.0e4, 3.0e5)), 0.3)
    rng = np.random.default_rng(7)
    f, pred = _near(rng, law, 6, True)
    r0, r_small = fs.respond(law, f, pred, 0.0), fs.respond(law, f, pred, 1e-12)
    np.testing.assert_allclose(r_small.P, r0.P, rtol=1e-9, atol=1e-9 * np.max(np.abs(r0.P)))
    r_big = fs.respond(law, f, pred, 1e9)
    F2 = f[:, [0, 1, 2, 3]].reshape(-1, 2, 2)
    Cinv = np.linalg.inv(np.einsum("nki,nkj->nij", F2, F2))
    expected = np.stack([Cinv[:, 0, 0], Cinv[:, 1, 1], f[:, 4] ** -2, Cinv[:, 0, 1]], axis=1)
    # the remaining branch stress is τ ~ c/β: relative 1e-9·τ_relax, so 1e-8 on C_v⁻¹
    np.testing.assert_allclose(r_big.state[:, :4], expected, rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(r_big.state[:, 4:8], expected, rtol=1e-8, atol=1e-8)
    assert np.max(np.abs(r_big.P)) < 1e-6 * np.max(np.abs(r0.P))


# ---------------------------------------------------------------------------------------------
# small-strain limit: Eq. 29 in closed form

def _linear_ramp_hold(model, gamma, D, rate, t1, t):
    """Eq. 29's stress (xx, yy, zz, xy) under ε(t) = rate·min(t, t1)·D (D symmetric, plane
    strain, tensor shear), each layer σ̇_i = E_i C1:ε̇ − (E_i/c_i) σ_i from rest, in closed form:
    ramp σ_i = c_i C1:ε̇ (1 − e^{−r_i t}); hold σ_i(t) = σ_i(t1) e^{−r_i (t − t1)}; spring
    E_s C1:ε, dashpot c_d C1:ε̇."""
    lam1, mu1 = gamma / ((1 + gamma) * (1 - 2 * gamma)), 1 / (2 * (1 + gamma))
    C1D = lam1 * (D[0] + D[1] + D[2]) * np.array([1.0, 1.0, 1.0, 0.0]) + 2 * mu1 * np.asarray(D)
    sig = np.zeros(4)
    for E, c in zip(model.E, model.c, strict=True):
        r = E / c
        ramp = c * rate * (1 - np.exp(-r * min(t, t1)))
        sig += C1D * ramp * np.exp(-r * max(t - t1, 0.0))
    sig += model.spring * rate * min(t, t1) * C1D
    sig += model.dashpot * (rate if t < t1 else 0.0) * C1D
    return sig


@pytest.mark.parametrize("name", list(LAWS))
def test_small_strain_limit_is_eq29_with_a_difference_proportional_to_strain(name):
    """Ramp (1 s) and hold (0.5 s) of a mixed plane-strain strain ε = a·D at amplitudes
    a = 1e-5, 1e-4, 1e-3; BDF2 with h = 2 ms (discretisation error ~ (h E/c)² ~ 1e-7 relative,
    below the geometric nonlinearity even at the smallest amplitude); samples within 3 steps of
    the ramp's end (a rate jump for the dashpot) are skipped. Observed: max difference / peak =
    0.77 a (neo-Hookean), 0.91 a (Mooney–Rivlin w = 0.4), slope 1.00; asserted < 3a and slope in
    [0.9, 1.1]."""
    law = LAWS[name]
    D = np.array([0.3, -1.0, 0.0, 0.4])
    amps = np.array([1e-5, 1e-4, 1e-3])
    t1, t_end, h = 1.0, 1.5, 2e-3
    n_steps = int(round(t_end / h))
    s_nm1 = s_n = fs.initial_state(law, 3)
    err, peak = np.zeros(3), np.zeros(3)
    for k in range(1, n_steps + 1):
        t = k * h
        eps = np.outer(amps, D) * min(t, t1)
        # F = I + ε (symmetric displacement gradient): ½(F + Fᵀ) − I = ε exactly
        f = np.stack([1 + eps[:, 0], eps[:, 3], eps[:, 3], 1 + eps[:, 1], np.ones(3)], axis=1)
        pred, beta = ((4 * s_n - s_nm1) / 3, 2 * h / 3) if k > 1 else (s_n, h)
        r = fs.respond(law, f, pred, beta)
        s_nm1, s_n = s_n, r.state
        # dashpot: the ramp's end is a rate jump; compare away from the two samples after it
        if abs(t - t1) < 3 * h:
            continue
        sig = fs.cauchy_stress(f, r.P)
        for j, a in enumerate(amps):
            lin = _linear_ramp_hold(MODEL, 0.3, D, a, t1, t)
            peak[j] = max(peak[j], np.max(np.abs(lin)))
            err[j] = max(err[j], np.max(np.abs(sig[j] - lin)))
    rel = err / peak
    assert np.all(rel < 3 * amps), rel
    slope = np.polyfit(np.log(amps), np.log(rel), 1)[0]
    assert 0.9 <= slope <= 1.1, (rel, slope)


# ---------------------------------------------------------------------------------------------
# objectivity

def _rotate(f, theta):
    """Q(θ) F for in-plane rotations Q (F_zz unchanged)."""
    Q = np.stack([_rotation(t) for t in theta])
    F2 = np.einsum("nij,njk->nik", Q, f[:, :4].reshape(-1, 2, 2))
    return _as_f(F2, f[:, 4]), Q


@pytest.mark.parametrize("name", list(LAWS))
def test_superposed_rotations_rotate_the_stress_and_leave_the_state(name):
    """Through a 6-step BDF2 history with a rotation Q(t) superposed at every step (angles up to
    3 rad, changing each step): P(QF) = Q P(F) and the state (C_v⁻¹, E_d: Lagrangian) is the same,
    to round-off (1e-12 relative); a pure rotation gives no stress."""
    law = LAWS[name]
    rng = np.random.default_rng(8)
    f_at = _path(rng, 4, True)
    sa_m1 = sa = sb_m1 = sb = fs.initial_state(law, 4)
    h = 0.1
    for k in range(1, 7):
        f = f_at(k / 6)
        fb, Q = _rotate(f, rng.uniform(-3, 3, 4))
        pa, pb = ((4 * sa - sa_m1) / 3, (4 * sb - sb_m1) / 3) if k > 1 else (sa, sb)
        beta = 2 * h / 3 if k > 1 else h
        ra, rb = fs.respond(law, f, pa, beta), fs.respond(law, fb, pb, beta)
        QP = np.einsum("nij,njk->nik", Q, ra.P[:, :4].reshape(-1, 2, 2)).reshape(-1, 4)
        scale = np.max(np.abs(ra.P))
        np.testing.assert_allclose(rb.P[:, :4], QP, atol=1e-12 * scale)
        np.testing.assert_allclose(rb.P[:, 4], ra.P[:, 4], atol=1e-12 * scale)
        np.testing.assert_allclose(rb.state, ra.state, atol=1e-12)
        sa_m1, sa, sb_m1, sb = sa, ra.state, sb, rb.state
    rigid, _ = _rotate(np.tile([1.0, 0.0, 0.0, 1.0, 1.0], (4, 1)), rng.uniform(-3, 3, 4))
    r = fs.respond(law, rigid, fs.initial_state(law, 4), 0.1)
    assert np.max(np.abs(r.P)) < 1e-10 * law.model.E[0]
    np.testing.assert_allclose(r.state, fs.initial_state(law, 4), atol=1e-14)


# ---------------------------------------------------------------------------------------------
# time stepping against the independent ODE reference

def _march(law, kind, stretch, t_end, n_steps, bdf2):
    """Material-point uniaxial test stepped with respond (BE, or BDF2 after one BE step), the
    lateral stretch from P_xx = 0 by Newton on the consistent tangent; returns P_yy(t_end)."""
    h = t_end / n_steps
    s_m1 = s = fs.initial_state(law, 1)
    lat, fzz = 1.0, np.ones(1)
    for k in range(1, n_steps + 1):
        ly = stretch(k * h)
        pred, beta = ((4 * s - s_m1) / 3, 2 * h / 3) if bdf2 and k > 1 else (s, h)
        for _ in range(30):
            f = np.array([[lat, 0.0, 0.0, ly, 1.0 if kind == "plane-strain" else lat]])
            if kind == "plane-stress":
                r, fzz = fs.plane_stress_response(law, f[:, :4], pred, beta, fzz_guess=fzz)
                slope = r.A[0, 0, 0]
            else:
                r = fs.respond(law, f, pred, beta)
                slope = r.A[0, 0, 0] + (r.A[0, 0, 4] if kind == "axisymmetric" else 0.0)
            step = -r.P[0, 0] / slope
            lat += step
            if abs(step) < 1e-14:
                break
        s_m1, s = s, r.state
    return r.P[0, 3]


@pytest.mark.parametrize("kind", ["plane-strain", "axisymmetric"])
def test_bdf2_and_backward_euler_converge_to_the_ode_reference_with_orders_2_and_1(kind):
    """50 % compression (λ_y = 1 − t²/2 over 1 s, smooth so both schemes reach their order) of
    the Mooney–Rivlin law with two branches, a spring and a dashpot; error of P_yy(1 s) against
    finite_strain_reference (Radau, rtol 1e-10: its error is ≪ the finest step's) for 10…80
    steps. Observed orders 1.02 (BE) and 1.91 (BDF2; successive ratios 3.6, 3.8, 3.9 → 4); at
    80 steps BE is within 5e-3 and BDF2 within 1.3e-4 of the reference."""
    from rheosim.physics import finite_strain_reference as ref
    law = fs.FiniteLaw(ParallelModel(E=(1e4, 3e4), c=(1e4, 3e4), dashpot=2e3, spring=5e3), 0.3,
                       fs.Stiffening("mooney-rivlin", 0.3))

    def stretch(t):
        return 1.0 - 0.5 * t * t

    exact = ref.uniaxial_compression(law, kind, stretch, [0.0, 1.0], lambda t: -t).P_yy[-1]
    steps = np.array([10, 20, 40, 80])
    for bdf2, lo, hi, final in ((False, 0.9, 1.1, 1e-2), (True, 1.8, 2.2, 3e-4)):
        err = [abs(_march(law, kind, stretch, 1.0, int(m), bdf2) - exact) for m in steps]
        order = -np.polyfit(np.log(steps), np.log(err), 1)[0]
        assert lo <= order <= hi, (bdf2, err, order)
        assert err[-1] < final * abs(exact)


def test_plane_stress_stepping_matches_the_ode_reference():
    """The plane-stress condensation in a stepped uniaxial test: BDF2, 80 steps, within the BDF2
    error seen in the axisymmetric run (the homogeneous plane-stress and 3D uniaxial tests are the
    same state), 3e-4 relative."""
    from rheosim.physics import finite_strain_reference as ref
    law = fs.FiniteLaw(ParallelModel(E=(1e4,), c=(1e4,), dashpot=2e3, spring=5e3), 0.3)

    def stretch(t):
        return 1.0 - 0.5 * t * t

    exact = ref.uniaxial_compression(law, "plane-stress", stretch, [0.0, 1.0], lambda t: -t)
    got = _march(law, "plane-stress", stretch, 1.0, 80, True)
    assert abs(got - exact.P_yy[-1]) < 3e-4 * abs(exact.P_yy[-1])


# ---------------------------------------------------------------------------------------------
# energy and dissipation

@pytest.mark.parametrize("name", list(LAWS))
def test_stress_is_the_derivative_of_the_stored_energy_with_the_state_frozen(name):
    """β = 0 (state frozen, no dashpot stress): P = ∂W/∂F by central differences of
    stored_energy (all branches at a non-trivial C_v⁻¹ + the spring), relative 1e-6."""
    law = LAWS[name]
    rng = np.random.default_rng(9)
    f, pred = _near(rng, law, 6, True)
    P = fs.respond(law, f, pred, 0.0).P
    (dW,) = _central(lambda g: (fs.stored_energy(law, g, pred),), f)
    assert _rel(P, dW) < TOL


def test_dissipation_is_non_negative_on_random_histories():
    """Random laws (γ ∈ (−0.9, 0.49), both elastic laws) along random 50 %-strain histories:
    D ≥ 0 at every point and step (it is a positive-definite quadratic form in τ_e and Ė)."""
    rng = np.random.default_rng(10)
    for trial in range(6):
        gamma = rng.uniform(-0.9, 0.49)
        st = fs.Stiffening("mooney-rivlin", rng.uniform(0, 0.9)) if trial % 2 else fs.Stiffening()
        law = fs.FiniteLaw(ParallelModel(E=rng.uniform(1e3, 1e5, 2), c=rng.uniform(1e3, 1e5, 2),
                                         dashpot=rng.uniform(0, 1e4), spring=rng.uniform(0, 1e4)),
                           gamma, st)
        f_at = _path(rng, 20, True)
        s = fs.initial_state(law, 20)
        for k in range(1, 6):
            f, f_old = f_at(k / 5), f_at((k - 1) / 5)
            s = fs.respond(law, f, s, 0.2).state
            D = fs.dissipation_rate(law, f, s, (f - f_old) / 0.2)
            assert np.all(D >= 0.0)
            assert np.max(D) > 0.0


@pytest.mark.parametrize("name", list(LAWS))
def test_dissipation_equals_stress_power_minus_energy_rate_to_first_order(name):
    """Thermodynamic consistency along a backward-Euler history: (P:ΔF − ΔW)/h − D → 0 like
    O(h). The path is fast (50 % strain and up to a full turn in 1 s), so the constant is large:
    observed relative errors 0.41, 0.21, 0.10 at h = 1/40, 1/80, 1/160 s, order 1.00; asserted
    order in [0.9, 1.1] and < 0.15 at the finest h."""
    law = LAWS[name]
    rng = np.random.default_rng(11)
    f_at = _path(rng, 3, True)
    errs, hs = [], []
    for n_steps in (40, 80, 160):
        h = 1.0 / n_steps
        s = fs.initial_state(law, 3)
        # march to t = 0.5, then one measured step
        for k in range(1, n_steps // 2 + 1):
            s_old = s
            r = fs.respond(law, f_at(k * h), s, h)
            s = r.state
        f_new, f_old = f_at(n_steps // 2 * h), f_at((n_steps // 2 - 1) * h)
        power = np.sum(r.P * (f_new - f_old), axis=1) / h
        dW = (fs.stored_energy(law, f_new, s) - fs.stored_energy(law, f_old, s_old)) / h
        D = fs.dissipation_rate(law, f_new, s, (f_new - f_old) / h)
        errs.append(np.max(np.abs(power - dW - D) / D))
        hs.append(h)
    order = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    assert 0.9 <= order <= 1.1, (errs, order)
    assert errs[-1] < 0.15


def _warm_case(law, seed: int, n: int, nudge: float):
    """(f, s_pred, respond at β = 0.3 from the closed form, the local start respond_warm leaves
    at f·(1 + nudge)): n far points of a random path (seed)."""
    f_at = _path(np.random.default_rng(seed), n, far=True)
    s = _history(law, f_at)
    f = f_at(1.0)
    return f, s, fs.respond(law, f, s, 0.3), fs.respond_warm(law, f * (1.0 + nudge), s, 0.3)[1]


@pytest.mark.parametrize("name", sorted(LAWS))
def test_respond_warm_is_respond_from_a_nearby_start(name: str) -> None:
    """The local flow solve started at the b_e of a nearby F (the previous global Newton
    iterate's, with its b_tr and factors: the start is a Newton step from it) finds the same
    root as from the closed form: P, A and the state within 1e-12 of their size; a start of the
    wrong shape is ignored."""
    law = LAWS[name]
    f, s, cold, be = _warm_case(law, 5, 40, 1e-3)
    # a start from another s_pred with the same β (the local problem depends on s_pred only
    # through b_tr: the previous step's call) finds the same root too
    _, be_other = fs.respond_warm(law, f, s * (1.0 + 1e-3), 0.3)
    for start in (be, be_other, [b[:, :5] for b in be]):
        warm, be_next = fs.respond_warm(law, f, s, 0.3, start)
        for key in ("P", "A", "state"):
            a, b = getattr(cold, key), getattr(warm, key)
            assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(a)), key
        assert be_next[0].shape == (law.n_branches, 40)


def test_inputs_above_one_block_are_the_blocks_joined() -> None:
    """respond and plane_stress_response split inputs above one block (_block_size points) and
    join the parts: the same numbers as the points taken in two halves of one block each."""
    from rheosim.physics._finite_update import _block_size

    law = LAWS["mooney-rivlin"]
    n = 2 * _block_size(law) + 7
    rng = np.random.default_rng(11)
    f = np.tile(np.array([1.0, 0.0, 0.0, 1.0, 1.0]), (n, 1)) + 0.05 * rng.standard_normal((n, 5))
    s = np.tile(fs.initial_state(law, 1), (n, 1))
    whole = fs.respond(law, f, s, 0.3, sensitivities=True)
    ps, fzz = fs.plane_stress_response(law, f[:, :4], s, 0.3)
    h = n // 2
    for a, b in ((0, h), (h, n)):
        part = fs.respond(law, f[a:b], s[a:b], 0.3, sensitivities=True)
        for key in ("P", "A", "state", "dP_dpred", "dstate_df", "dstate_dpred"):
            np.testing.assert_allclose(getattr(whole, key)[a:b], getattr(part, key),
                                       rtol=1e-12, atol=1e-9)
        p2, z2 = fs.plane_stress_response(law, f[a:b, :4], s[a:b], 0.3)
        np.testing.assert_allclose(ps.P[a:b], p2.P, rtol=1e-10, atol=1e-7)
        np.testing.assert_allclose(fzz[a:b], z2, rtol=1e-10)


@pytest.mark.parametrize("name", sorted(LAWS))
def test_deferred_tangent_is_the_tangent_of_respond(name: str) -> None:
    """respond_deferred (the engine's call: the tangent computed on demand from the kept local
    factors) gives respond's P, state and, when asked, A — to 1e-12 of their size (the same
    arithmetic), with and without a warm start."""
    law = LAWS[name]
    f, s, ref, be = _warm_case(law, 6, 30, 1e-4)
    for start in (None, be):
        r, _, tangent = fs.respond_deferred(law, f, s, 0.3, start)
        assert r.A is None
        for key, value in (("P", r.P), ("state", r.state), ("A", tangent())):
            a = getattr(ref, key)
            assert np.max(np.abs(value - a)) <= 1e-12 * np.max(np.abs(a)), key


def _flow_case(monkeypatch, law, seed: int, move: float):
    """A local flow problem near a solved one: (stack, β, (b_e, b_tr, LU) solved, b_tr moved by
    ``move`` relative, its cold Newton solution, the list newton_system calls append to, the
    unpatched newton_system)."""
    from rheosim.physics import _finite_flow as flow

    rng = np.random.default_rng(seed)
    f, pred = _near(rng, law, 6, True)
    beta, nb, n = 0.7, law.n_branches, f.shape[0]
    s4 = [np.ascontiguousarray(pred[:, k:4 * nb:4].T) for k in range(4)]
    F = [np.repeat(f[:, j][None], nb, axis=0) for j in range(5)]
    btr = kern.elastic_b(F, s4)[1]
    st = flow._stack(law, n, beta)
    y, LU, _ = flow._local_solve_parts(st, btr, beta)
    btr2 = [b * (1.0 + move * rng.standard_normal(b.shape)) for b in btr]
    cold = flow._local_solve_parts(st, btr2, beta)[0]
    calls = []
    system = flow._Stack.newton_system
    monkeypatch.setattr(flow._Stack, "newton_system",
                        lambda self, *a: calls.append(1) or system(self, *a))
    return st, beta, (y, btr, LU), btr2, cold, calls, system


def test_local_solve_that_takes_its_last_correction_returns_a_consistent_state(monkeypatch):
    """A warm local flow solve (a LocalStart 1e-5 away in b_tr: its predictor is ~1e-10 off)
    takes the correction below _ACCEPT_TOL without a second Newton system: one system is
    built, the returned b_e solves R = 0 as tightly as a cold solve (1e-13 of |b_e|, the
    cold solve's own test), and τ's invariant parts are those of the returned b_e exactly (the
    stress is the returned state's)."""
    from rheosim.physics import _finite_flow as flow
    from rheosim.physics import _finite_tangent as tan

    st, beta, (y, btr, LU), btr2, cold, calls, system = _flow_case(
        monkeypatch, LAWS["mooney-rivlin"], 7, 1e-5)
    y2, _, parts2 = flow._local_solve_parts(st, btr2, beta, flow.LocalStart(y, btr, LU))
    assert len(calls) == 1
    R = system(st, btr2, y2)[0]
    assert max(float(np.abs(r).max()) for r in R) <= 1e-13 * max(float(np.abs(c).max())
                                                                for c in y2)
    for a, b in zip(y2, cold, strict=True):
        assert np.abs(a - b).max() <= 1e-13 * np.abs(b).max()
    exact = tan.isotropic_parts(y2, st.mu, st.lam, st.wm)
    for a, b in zip(parts2[:3], exact[:3], strict=True):
        assert np.array_equal(a, b)


@pytest.mark.parametrize(("name", "move"), [("mooney-rivlin", 1e-4), ("neo-hookean", 1e-4),
                                            ("mooney-rivlin", 3e-2)])
def test_chord_local_solve_builds_no_system_and_solves_as_newton(monkeypatch, name: str,
                                                                 move: float) -> None:
    """The chord iterations on a warm start's factors (the engine's deferred call): for a
    start 1e-4 away in b_tr (a global Newton iterate's move) no Jacobian is built and nothing
    is factorized, and the b_e is within 1e-13 of |b_e| of the root (its Newton correction
    J⁻¹R there: the Newton solve's own tolerance; the chord stops at an estimated error of
    1e-13, Newton's quadratic step at ~1e-18) and equals the cold Newton solve's to 2e-13
    (both within 1e-13 of the root); 3e-2 away (a new step's first
    iterate) the contraction is slower and it may end in Newton, with the same accuracy. Its
    stress is τ of the returned b_e exactly."""
    from rheosim.physics import _finite_flow as flow
    from rheosim.physics import _finite_tangent as tan

    law = LAWS[name]
    st, beta, (y, btr, LU), btr2, cold, calls, system = _flow_case(monkeypatch, law, 5, move)
    y2, factors, values = flow._local_solve_chord(st, btr2, beta, flow.LocalStart(y, btr, LU))
    if move < 1e-3:
        assert calls == [] and factors is None
    R, J, _ = system(st, btr2, y2)
    error = kern.lu_solve(kern.lu_factor(J), R)   # the Newton correction there: the error
    size = max(float(np.abs(c).max()) for c in y2)
    assert max(float(np.abs(e).max()) for e in error) <= 1e-13 * size
    for a, b in zip(y2, cold, strict=True):  # both within 1e-13 of the root
        assert np.abs(a - b).max() <= 2e-13 * np.abs(b).max()
    if law.stiffening.mooney_rivlin and factors is None:
        exact = tan.isotropic_values(y2, st.mu, st.lam, st.wm)
        assert all(np.array_equal(a, b) for a, b in zip(values, exact, strict=True))
