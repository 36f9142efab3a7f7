"""The exact 1D unilateral model (rheosim.physics.unilateral) against an independent numerical
integration: the same equations written as ODEs in the branch stresses and solved by
scipy's Radau with event location (rtol 1e-11), lift-off where σ = 0, re-contact where the
body meets the plate, force steps with the springs' instantaneous jump.

Tolerance 1e-7 of the peak stress / of the deepest displacement: the reference's own error
at rtol 1e-11 over ~10 time constants is ~1e-9; event times are compared to 1e-6 s.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from rheosim.physics.models import ParallelModel
from rheosim.physics.response import stress_response
from rheosim.physics.unilateral import FORCE, FREE, MOVE, PlateSegment, unilateral_response

V = 1e-3


def reference(model: ParallelModel, segments, t_eval):  # noqa: C901 (a reference, kept flat)
    """Independent 1D unilateral integration: returns σ, e, plate, lift-offs, re-contacts."""
    E, c = np.asarray(model.E, float), np.asarray(model.c, float)
    tau, Es, cd = c / E, model.spring, model.dashpot
    K = Es + E.sum()
    n = E.size

    def sigma_of(y, edot):
        return Es * y[n] + cd * edot + y[:n].sum()

    def rhs_touch(t, y, v, q):
        return np.append(E * v - y[:n] / tau, v)

    def edot_free(y, q, qdot):
        if cd > 0:
            return (q - Es * y[n] - y[:n].sum()) / cd
        return (qdot + (y[:n] / tau).sum()) / K

    def rhs_free(t, y, v, q):
        ed = edot_free(y, q, 0.0)
        return np.append(E * ed - y[:n] / tau, ed)

    y = np.zeros(n + 1)
    p, on, t0 = 0.0, True, 0.0
    pieces, lifts, meets = [], [], []
    for seg in segments:
        t1 = t0 + seg.duration
        if seg.kind in (FORCE, FREE):
            q = seg.load if seg.kind == FORCE else 0.0
            if cd == 0:
                jump = (q - Es * y[n] - y[:n].sum()) / K
                y = np.append(y[:n] + E * jump, y[n] + jump)
            sol = solve_ivp(rhs_free, (t0, t1), y, args=(0.0, q), method="Radau", rtol=1e-11,
                            atol=1e-16, dense_output=True)
            pieces.append((t0, t1, "force" if seg.kind == FORCE else "free", sol.sol, q, None))
            y = sol.sol(t1)
            on = seg.kind == FORCE
            p = y[n] if seg.kind == FORCE else np.nan
            t0 = t1
            continue
        v = seg.rate
        t = t0
        while t < t1 - 1e-12:
            pa = p

            def lift(s, yy, v=v, q=0.0):
                return sigma_of(yy, v)

            def meet(s, yy, v=v, q=0.0, pa=pa, ta=t):
                return yy[n] - (pa + v * (s - ta))

            lift.terminal = meet.terminal = True
            lift.direction = meet.direction = -1
            sol = solve_ivp(rhs_touch if on else rhs_free, (t, t1), y, args=(v, 0.0),
                            events=lift if on else meet, method="Radau", rtol=1e-11,
                            atol=1e-16, dense_output=True)
            hit = sol.status == 1 and sol.t_events[0].size and sol.t_events[0][0] > t + 1e-9
            te = float(sol.t_events[0][0]) if hit else t1
            pieces.append((t, te, "touch" if on else "free", sol.sol, 0.0, (pa, v, t)))
            y = sol.sol(te)
            p = pa + v * (te - t)
            if hit:
                (lifts if on else meets).append(te)
                on = not on
            t = te
        t0 = t1
    sig, e, plate = np.zeros(t_eval.size), np.zeros(t_eval.size), np.zeros(t_eval.size)
    for a, b, kind, f, q, mv in pieces:
        sel = (t_eval > a) & (t_eval <= b)
        if not sel.any():
            continue
        Y = f(t_eval[sel])
        e[sel] = Y[n]
        if kind == "touch":
            pa, v, ta = mv
            sig[sel] = Es * Y[n] + cd * v + Y[:n].sum(axis=0)
            plate[sel] = Y[n]
        elif kind == "force":
            sig[sel], plate[sel] = q, Y[n]
        else:
            plate[sel] = np.nan if mv is None else mv[0] + mv[1] * (t_eval[sel] - mv[2])
    return sig, e, plate, lifts, meets


TPA = [PlateSegment(5.0, MOVE, rate=V), PlateSegment(5.0, MOVE, rate=-V),
       PlateSegment(5.0, MOVE), PlateSegment(5.0, MOVE, rate=V),
       PlateSegment(5.0, MOVE, rate=-V), PlateSegment(10.0, FREE)]

MODELS = {
    "clay": ParallelModel(E=(3.1753e4, 7.2168e4), c=(1.3291e7, 6.9737e5)),
    "gel": ParallelModel(E=(2.0e4, 5.0e4), c=(2.0e5, 2.5e4)),
    "spring": ParallelModel(E=(2.0e4, 5.0e4), c=(2.0e5, 2.5e4), spring=1e4),
    "dashpot": ParallelModel(E=(2.0e4, 5.0e4), c=(2.0e5, 2.5e4), dashpot=3e4),
    "both": ParallelModel(E=(2.0e4, 5.0e4), c=(2.0e5, 2.5e4), dashpot=3e4, spring=1e4),
    "three": ParallelModel(E=(8e3, 2e4, 3e4), c=(4e6, 2e5, 3e3)),
}


@pytest.mark.parametrize("name", sorted(MODELS))
def test_tpa_with_lift_off_and_re_contact_matches_the_ode(name):
    model = MODELS[name]
    t = np.linspace(0.0, 35.0, 1401)
    got = unilateral_response(model, TPA, t)
    sig, e, plate, lifts, meets = reference(model, TPA, t)
    peak = np.max(np.abs(sig))
    assert np.max(np.abs(got.stress - sig)) < 1e-7 * peak
    assert np.max(np.abs(got.body - e)) < 1e-7 * 5e-3
    assert np.allclose(got.lift_offs, lifts, atol=1e-6)
    assert np.allclose(got.re_contacts, meets, atol=1e-6)
    assert len(got.lift_offs) >= 1
    free = ~got.contact & np.isfinite(got.plate)
    assert np.all(got.body[free] >= got.plate[free] - 1e-12)   # the plate is above the body


@pytest.mark.parametrize("name", ["gel", "spring", "dashpot", "both", "three"])
def test_push_creep_release_matches_the_ode(name):
    model = MODELS[name]
    segs = [PlateSegment(2.0, MOVE, rate=V), PlateSegment(20.0, FORCE, load=60.0),
            PlateSegment(20.0, FREE)]
    t = np.linspace(0.0, 42.0, 841)
    got = unilateral_response(model, segs, t)
    sig, e, _, _, _ = reference(model, segs, t)
    assert np.max(np.abs(got.body - e)) < 1e-7 * np.max(np.abs(e))
    assert np.max(np.abs(got.stress - sig)) < 1e-7 * np.max(np.abs(sig))


def test_full_contact_equals_the_bilateral_stress_response():
    """Push and hold (never tensile): σ is stress_response of the plate displacement."""
    model = MODELS["both"]
    segs = [PlateSegment(4.0, MOVE, rate=V), PlateSegment(6.0, MOVE)]
    t = np.linspace(0.0, 10.0, 501)
    got = unilateral_response(model, segs, t)
    want = stress_response(model, t, np.minimum(t, 4.0) * V)
    assert got.lift_offs == ()
    assert np.max(np.abs(got.stress[1:] - want[1:])) < 1e-10 * want.max()


def test_absolute_path_segments_and_homogeneity():
    """A tabulated path (absolute starts) gives the move segments' response; scaling every
    modulus by k scales the stress by k and leaves the events where they were (the exact
    structure the fits use)."""
    model = MODELS["gel"]
    t = np.linspace(0.0, 35.0, 701)
    a = unilateral_response(model, TPA, t)
    k = 3.7
    scaled = ParallelModel(E=tuple(k * np.asarray(model.E)), c=tuple(k * np.asarray(model.c)))
    b = unilateral_response(scaled, TPA, t)
    assert np.allclose(b.stress, k * a.stress, rtol=1e-12, atol=1e-12 * a.stress.max())
    assert np.allclose(b.lift_offs, a.lift_offs, atol=1e-9)
    path = [PlateSegment(5.0, MOVE, rate=V, start=0.0), PlateSegment(5.0, MOVE, rate=-V),
            PlateSegment(5.0, MOVE, start=0.0), PlateSegment(5.0, MOVE, rate=V, start=0.0),
            PlateSegment(5.0, MOVE, rate=-V), PlateSegment(10.0, FREE)]
    c = unilateral_response(model, path, t)
    assert np.allclose(c.stress, a.stress, atol=1e-12 * a.stress.max())


def test_many_short_segments_after_a_long_one_finish():
    """Regression: 256 chords of a sine (31 ms each) after a 2 s move. Sums of spans left the
    clock ~1e-16 s short of a chord's end and the walk looped on ever smaller remainders; the
    clock now ends each segment exactly. Two lift-offs and re-contacts per cycle at most."""
    model = MODELS["gel"]
    tau = np.linspace(0.0, 8.0, 257)
    d = 5e-4 * np.sin(2 * np.pi * 0.5 * tau)
    segs = [PlateSegment(2.0, MOVE, rate=V)] + [
        PlateSegment(tau[k + 1] - tau[k], MOVE, rate=(d[k + 1] - d[k]) / (tau[k + 1] - tau[k]))
        for k in range(256)]
    t = np.linspace(0.0, 10.0, 501)
    got = unilateral_response(model, segs, t)
    assert np.all(got.stress >= 0.0) and len(got.lift_offs) <= 8
    free = ~got.contact & np.isfinite(got.plate)
    assert np.all(got.body[free] >= got.plate[free] - 1e-12)
