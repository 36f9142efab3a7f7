"""Tests of rheosim.physics.finite_strain: the finite-strain parallel model at a material point.

Finite differences use central differences with step h = 1e-6 on O(1) deformation gradients:
truncation O(h²) ~ 1e-12 and round-off ~ ε/h ~ 1e-10 relative, so the 1e-6 tolerance of the
brief leaves four orders of margin while a wrong term (O(1) relative) cannot pass.
"""

from __future__ import annotations

import numpy as np
import pytest

from rheosim.errors import ModelError
from rheosim.physics import finite_strain as fs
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
