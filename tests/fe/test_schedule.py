"""Any plate schedule on the FE engine: unilateral contact (lift-off, re-contact), creep, paths,
sines — against independent 1D mathematics (rheosim.fe.contact).

The 1D reference. With one Poisson's ratio for all layers and a contact set that changes all at
once, the FE plate force is F(t) = G·σ(t) with σ the 1D stress of the strain history ε(t) = d(t)/L
(d the plate displacement): in the homogeneous setting (full-width slip plate, roller floor,
uniaxial plane strain) G = W·h/(1 − γ²) and L = H; under any plate G = g (the plate-force factor
of rheosim.fe.quasistatic) and L = 1 m (ε then is "plate displacement", strain rate = speed).
Contact in 1D: in contact ε = d/L and σ̇_i = E_i ε̇ − r_i σ_i; the plate leaves when σ = Σσ_i
reaches 0 (turning tensile); off contact σ = 0, so ΣE ε̇ = Σ r_i σ_i (free recovery); contact
again when d/L reaches ε. Integrated with scipy's Radau at rtol 1e-11 with event location.

Tolerances: 1e-3 of the peak force (the issue's) unless stated; observed errors are 1e-6-1e-4
of the peak (BDF2 error, inertial transients after velocity jumps, ρ = 1200 kg/m³).
"""

from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from rheosim.errors import ProtocolError
from rheosim.fe.mesh import plate_edges, rectangle_mesh
from rheosim.fe.protocol import Phase, PlatePath, Protocol, push_hold_release
from rheosim.fe.quasistatic import QuasiStatic
from rheosim.fe.solver import Body, OutputOptions, SolverOptions, simulate
from rheosim.physics.conversion import to_serial
from rheosim.physics.models import ParallelModel
from rheosim.physics.response import strain_response

W, H, THICK, RHO = 0.06, 0.02, 0.03, 1200.0
V = 1e-3
GAMMA = 0.2902
CLAY = ParallelModel(E=(3.1753e4, 7.2168e4), c=(1.3291e7, 6.9737e5))  # Table I, clay, set 1
G_HOM = W * THICK / (1 - GAMMA**2)  # homogeneous plane strain: F = G_HOM·σ(d/H)
# move down, hold, move up (lift-off), hold off the body, move down (re-contact), hold
SCHEDULE = [(5.0, V), (5.0, 0.0), (5.0, -V), (5.0, 0.0), (8.0, V), (5.0, 0.0)]


def contact_1d(model, length, pieces, start_on=True):
    """1D column under a rigid plate with unilateral contact (module docstring).

    pieces : (duration s, plate velocity m/s) in order; start_on : False if the plate leaves at
    once (it starts touching and moves up). Returns (stress(t) → (σ Pa, ε), events
    [(time s, "lift" | "contact")])."""
    E, c = np.asarray(model.E, float), np.asarray(model.c, float)
    r = E / c
    durs, vels = np.array([p[0] for p in pieces]), np.array([p[1] for p in pieces])
    ends = np.cumsum(durs)
    d_start = np.concatenate([[0.0], np.cumsum(durs * vels)[:-1]])

    def plate(t):
        k = min(int(np.searchsorted(ends, t, side="right")), len(pieces) - 1)
        return d_start[k] + vels[k] * (t - (ends[k] - durs[k]))

    def touching(s, y, v):
        return np.append(E * v / length - r * y[:-1], v / length)

    def free(s, y, v):
        rate = (r * y[:-1]).sum() / E.sum()
        return np.append(E * rate - r * y[:-1], rate)

    def lift(s, y, v):
        return y[:-1].sum()

    def meet(s, y, v):
        return plate(s) / length - y[-1]

    lift.terminal = meet.terminal = True
    lift.direction, meet.direction = -1, 1
    segments, events = [], []
    y, t, on = np.zeros(len(E) + 1), 0.0, start_on
    while t < ends[-1] - 1e-12:
        k = int(np.searchsorted(ends, t + 1e-12, side="right"))
        sol = solve_ivp(touching if on else free, (t, ends[k]), y, args=(vels[k],),
                        events=lift if on else meet, method="Radau", rtol=1e-11, atol=1e-15,
                        dense_output=True)
        hit = sol.status == 1 and sol.t_events[0][0] > t + 1e-9
        t_end = sol.t_events[0][0] if hit else ends[k]
        segments.append((t, t_end, on, sol.sol))
        y = sol.sol(t_end)
        if hit:
            events.append((t_end, "lift" if on else "contact"))
            on = not on
        t = t_end

    def stress(tq):
        tq = np.atleast_1d(tq)
        sigma, eps = np.zeros(tq.size), np.zeros(tq.size)
        for a, b, touching_, sol in segments:
            q = (tq >= a) & (tq <= b)
            if q.any():
                Y = sol(tq[q])
                eps[q] = Y[-1]
                sigma[q] = Y[:-1].sum(axis=0) if touching_ else 0.0
        return sigma, eps

    return stress, events


def _homogeneous(phases, unilateral=True):
    return Protocol(tuple(phases), W, W / 2, contact="slip", floor="rollers",
                    unilateral=unilateral)


def _moves(schedule):
    return [Phase(f"step{i}", d, v) for i, (d, v) in enumerate(schedule)]


def _edges(res):
    """(lift-off time, re-contact time) from the contact width, s: the samples at the events
    (each event is a sample, the last one with the old contact set)."""
    off = np.flatnonzero(res.contact_width == 0.0)
    return res.time[off[0] - 1], res.time[off[-1]]


@pytest.fixture(scope="module")
def homogeneous_runs():
    mesh = rectangle_mesh(W, H, 6, 3, "crossed")
    protocol = _homogeneous(_moves(SCHEDULE))
    runs = {dt: simulate(Body(mesh, THICK, RHO), CLAY, GAMMA, protocol, SolverOptions(dt=dt),
                         OutputOptions(interval=0.5))
            for dt in (None, 0.08, 0.04, 0.02)}
    return mesh, protocol, runs


def test_lift_off_and_re_contact_match_1d(homogeneous_runs):
    """Lift-off where the 1D stress turns tensile, zero force and free recovery off the body,
    re-contact where the plate meets the recovered surface, force vs 1D throughout."""
    mesh, protocol, runs = homogeneous_runs
    stress, events = contact_1d(CLAY, H, SCHEDULE)
    assert [e[1] for e in events] == ["lift", "contact"]
    (t_lift, _), (t_back, _) = events
    assert 10.0 < t_lift < 15.0 and 20.0 < t_back < 28.0
    for dt, res in runs.items():
        sigma, eps = stress(res.time)
        exact = G_HOM * sigma
        assert np.abs(res.plate_force - exact).max() < 1e-3 * exact.max(), dt
        lift, back = _edges(res)
        assert abs(lift - t_lift) < 1e-3 and abs(back - t_back) < 1e-3, dt  # observed <= 1e-4 s
        off = (res.time > lift) & (res.time <= back)
        assert np.all(res.plate_force[off] == 0.0)
        settled = ~off & (res.time > 0) & (np.abs(res.time - back) > 1e-6)  # nodes may follow
        assert np.all(res.contact_width[settled] == pytest.approx(W))  # within 1e-6 s
        # plate position is the prescribed schedule
        assert np.allclose(res.plate_position, protocol.plate_displacement(res.time), atol=1e-12)
    # free recovery of the top surface while off: u_y = −ε(t)·H (uniform compression)
    res = runs[None]
    top = mesh.nodes[:, 1] == H
    t_out = res.output_time
    off = (t_out > t_lift + 0.1) & (t_out < t_back - 0.1)
    assert off.sum() >= 10
    _, eps = stress(t_out[off])
    uy = res.displacement[off][:, top, 1]
    assert np.abs(uy + eps[:, None] * H).max() < 1e-3 * eps.max() * H
    assert res.phase_shapes.shape == (len(SCHEDULE), mesh.n_nodes, 2)
    assert res.phase_names == protocol.phase_names


def test_time_step_convergence_through_contact_changes(homogeneous_runs):
    """Fixed steps dt = 0.08, 0.04, 0.02 s: the force error against 1D (away from the first
    0.2 s after a velocity jump or contact change, where the inertial transient decides) and the
    re-contact time error fall at second order (observed ratios ~3.5-4 per halving)."""
    _, _, runs = homogeneous_runs
    stress, events = contact_1d(CLAY, H, SCHEDULE)
    jumps = np.concatenate([np.cumsum([0.0] + [d for d, _ in SCHEDULE]), [e[0] for e in events]])
    force_err, time_err = [], []
    for dt in (0.08, 0.04, 0.02):
        res = runs[dt]
        since = np.array([min(t - j for j in jumps if j <= t + 1e-12) for t in res.time])
        m = since > 0.2
        exact = G_HOM * stress(res.time)[0]
        force_err.append(np.abs(res.plate_force - exact)[m].max() / exact.max())
        time_err.append(abs(_edges(res)[1] - events[1][0]))
    for errors in (force_err, time_err):
        order = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
        assert np.all(order > 1.5), errors


def test_tabulated_path_equals_move_hold_phases(homogeneous_runs):
    """A file step with the same piecewise-linear schedule runs the same pieces: the same
    samples and forces (to rounding)."""
    mesh, _, runs = homogeneous_runs
    times = np.concatenate([[0.0], np.cumsum([d for d, _ in SCHEDULE])])
    disps = np.concatenate([[0.0], np.cumsum([d * v for d, v in SCHEDULE])])
    path = Phase("file", times[-1], plate_path=PlatePath.tabulated(times, disps))
    protocol = _homogeneous([path])
    res = simulate(Body(mesh, THICK, RHO), CLAY, GAMMA, protocol, SolverOptions(dt=0.04))
    ref = runs[0.04]
    assert res.time.size == ref.time.size
    assert np.abs(res.time - ref.time).max() < 1e-9
    assert np.abs(res.plate_force - ref.plate_force).max() < 1e-9 * ref.plate_force.max()
    assert np.allclose(res.plate_position, ref.plate_position, atol=1e-12)


def test_creep_under_a_constant_force_matches_the_1d_creep_response():
    """Force step F from the start: the plate position w(t) = H·ε(t), ε the creep response of the
    serial equivalent (Eq. 2) to σ = F/G_HOM; tolerance 1e-3 of the final position after the
    first 0.2 s (the force step rings the body's elastic waves, ~1 kHz, a dynamic response the
    quasi-static 1D creep has not; the steps damp it within ~0.1 s)."""
    mesh = rectangle_mesh(W, H, 6, 3, "crossed")
    F = 5.0
    protocol = _homogeneous([Phase("creep", 60.0, plate_force=F), Phase("off", 20.0, 0.0, False,
                                                                          True)])
    res = simulate(Body(mesh, THICK, RHO), CLAY, GAMMA, protocol)
    creep = res.time <= 60.0
    t = res.time[creep]
    eps = strain_response(to_serial(CLAY), t, np.full(t.size, F / G_HOM))  # a step at t = 0
    late = t > 0.2
    w = res.plate_position[creep]
    assert np.abs(w - H * eps)[late].max() < 1e-3 * H * eps.max()
    assert np.all(res.plate_force[creep][1:] == pytest.approx(F, rel=1e-12))
    assert np.all(np.isnan(res.plate_position[~creep]))
    assert np.all(res.contact_width[~creep] == 0.0)
    assert np.isnan(protocol.plate_displacement(np.array([10.0]))[0])
    assert not protocol.is_displacement_controlled


def test_creep_after_a_move_then_recovery_matches_1d():
    """Move down, then a force step down to F (still compressive, so the plate keeps contact):
    w vs the 1D ODE with σ = Σσ_i + E_s ε fixed, after an instantaneous elastic step of every
    spring. 1e-3 of w after the first 0.2 s of the creep (the force step rings the elastic waves,
    as above; observed ~3e-5)."""
    mesh = rectangle_mesh(W, H, 6, 3, "crossed")
    model = ParallelModel(E=(1e4, 3e4), c=(1e4, 1.5e4), spring=5e3)
    F = 2.0
    protocol = _homogeneous([Phase("down", 2.0, V), Phase("creep", 10.0, plate_force=F)])
    res = simulate(Body(mesh, THICK, RHO), model, GAMMA, protocol, SolverOptions(rtol=1e-6))
    E, r = np.asarray(model.E), np.asarray(model.E) / np.asarray(model.c)
    Es = model.spring

    def move(s, y):
        return np.append(E * V / H - r * y[:-1], V / H)

    sol = solve_ivp(move, (0, 2.0), np.zeros(3), method="Radau", rtol=1e-12, atol=1e-15)
    y = sol.y[:, -1]
    sigma0 = F / G_HOM  # the force jumps: instantaneous elastic step of every spring
    jump = (sigma0 - y[:-1].sum() - Es * y[-1]) / (E.sum() + Es)
    y = np.append(y[:-1] + E * jump, y[-1] + jump)

    def creep(s, y):  # Σσ_i + E_s ε = σ0 fixed: (ΣE + E_s) ε̇ = Σ r_i σ_i
        rate = (r * y[:-1]).sum() / (E.sum() + Es)
        return np.append(E * rate - r * y[:-1], rate)

    m = res.time > 2.2
    sol = solve_ivp(creep, (2.0, 12.0), y, method="Radau", rtol=1e-12, atol=1e-15,
                    dense_output=True)
    w = H * sol.sol(res.time[m])[-1]
    assert np.abs(res.plate_position[m] - w).max() < 1e-3 * w.max()


def test_sine_steady_state_matches_the_complex_modulus():
    """d = A sin(2πft) about the rest position (attached plate, bilateral), 8 cycles; the last
    two give the force's amplitude and phase: F = G_HOM·(A/H)·|E*| sin(ωt + δ), E*(ω) = E_s +
    Σ E_i iωτ_i/(1 + iωτ_i) + iωc_d. Tolerance 1e-3 with dt = 0.01 s = period/200 (observed
    6e-5, 2e-5 at dt = 0.005: BDF2's O((ωh)²) phase error; the start transient decays as
    e^(−t/τ), τ ≤ 1 s). Error control at the default rtol takes ~32 steps a cycle here (4e-3)."""
    mesh = rectangle_mesh(W, H, 6, 3, "crossed")
    model = ParallelModel(E=(1e4, 3e4), c=(1e4, 1.5e4), dashpot=2e3, spring=4e3)
    A, f = 2e-4, 0.5
    protocol = _homogeneous([Phase("sine", 8 / f, plate_path=PlatePath.sine(A, f))],
                            unilateral=False)
    res = simulate(Body(mesh, THICK, RHO), model, GAMMA, protocol, SolverOptions(dt=0.01))
    w = 2 * np.pi * f
    tau = np.asarray(model.c) / np.asarray(model.E)
    modulus = model.spring + np.sum(np.asarray(model.E) * 1j * w * tau / (1 + 1j * w * tau)) \
        + 1j * w * model.dashpot
    last = res.time >= 6 / f
    t = res.time[last]
    basis = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    (a, b, _), *_ = np.linalg.lstsq(basis, res.plate_force[last], rcond=None)
    fe = complex(a, b) / (G_HOM * A / H)  # F = Re(E*·(A/H)·G·e^{iωt}/i): sin → E', cos → E''
    assert abs(fe - modulus) < 1e-3 * abs(modulus)
    assert np.allclose(res.plate_position, A * np.sin(w * res.time), atol=1e-12)


# ---------------------------------------------------------------- non-homogeneous: TPA
TPA = [("down1", 5.0, V), ("up1", 5.0, -V), ("wait", 2.0, 0.0), ("down2", 5.0, V),
       ("up2", 5.0, -V)]


def _tpa(nx, ny, dt=None):
    plate = W / 3
    mesh = rectangle_mesh(W, H, nx, ny, "right", x_breaks=plate_edges(plate, W / 2))
    phases = [Phase(n, d, v, viscosity_switch=v < 0) for n, d, v in TPA]
    protocol = Protocol(tuple(phases), plate, W / 2, contact="stick", floor="fixed",
                        unilateral=True)
    res = simulate(Body(mesh, THICK, RHO), CLAY, GAMMA, protocol, SolverOptions(dt=dt))
    g = QuasiStatic.build(Body(mesh, THICK, 1000.0), plate, W / 2).plate_force_factor(GAMMA)
    return res, g


@pytest.fixture(scope="module")
def tpa_runs():
    return {size: _tpa(*size) for size in ((12, 4), (24, 8), (48, 16))}


def test_tpa_narrow_stick_plate_contact_conditions_and_1d(tpa_runs):
    """Two-cycle compression with a stick plate a third of the width: the plate leaves the body
    on the way up and meets it again on the way down. Contact conditions hold (tensile reactions
    below 1e-5 of the peak force, penetration below 1e-5 of the depth: the event is located at the
    linear zero of the gap or reaction, the state there is the quadratic dense output, and their
    mismatch is ~1e-6), and with one γ the force is g·σ_1D of the plate displacement with
    unilateral contact (module docstring), on every mesh, to 1e-3 of the peak."""
    stress, events = contact_1d(CLAY, 1.0, [(d, v) for _, d, v in TPA])
    assert [e[1] for e in events] == ["lift", "contact", "lift"]
    for res, g in tpa_runs.values():
        peak = res.plate_force.max()
        assert res.contact_tension.max() < 1e-5 * peak
        assert res.penetration.max() < 1e-5 * 5 * V
        exact = g * stress(res.time)[0]
        assert np.abs(res.plate_force - exact).max() < 1e-3 * peak
        assert res.contact_width.max() == pytest.approx(W / 3)
        assert np.all(res.plate_force >= -1e-5 * peak)


def test_tpa_force_converges_under_mesh_and_time_step_refinement(tpa_runs):
    """Peak forces of the two cycles on 12×4, 24×8, 48×16: the differences shrink (the stick
    edges' singularity makes the order ~1); and on 24×8 fixed dt = 0.04, 0.02, 0.01 s: the
    differences of the force shrink at second order."""
    peaks = []
    for res, _ in tpa_runs.values():
        second = res.time > 12.0
        peaks.append([res.plate_force[~second].max(), res.plate_force[second].max()])
    diffs = np.abs(np.diff(np.array(peaks), axis=0))
    assert np.all(diffs[1] < 0.8 * diffs[0])
    grid = np.linspace(0.5, 21.5, 43)
    forces = [_tpa(24, 8, dt)[0].force_at(grid) for dt in (0.04, 0.02, 0.01)]
    d1, d2 = np.abs(forces[1] - forces[0]).max(), np.abs(forces[2] - forces[1]).max()
    assert d2 < 0.35 * d1  # second order: 0.25


# ---------------------------------------------------------------- protocol values and errors
def test_schedule_protocol_validation():
    with pytest.raises(ProtocolError, match="'b'.*duration"):
        Phase("b", 0.0, V)
    with pytest.raises(ProtocolError, match="'p'.*increase"):
        Phase("p", 1.0, plate_path=PlatePath.tabulated([0.0, 0.5, 0.4], [0, 1e-3, 2e-3]))
    with pytest.raises(ProtocolError, match="'c'.*re-attaches"):
        _homogeneous([Phase("r", 1.0, 0.0, False), Phase("c", 1.0, plate_force=1.0)])
    with pytest.raises(ProtocolError, match="'m'.*re-attaches"):
        _homogeneous([Phase("r", 1.0, 0.0, False), Phase("m", 1.0, V)])
    with pytest.raises(ProtocolError, match="one of"):
        Phase("x", 1.0, V, plate_force=1.0)
    mesh = rectangle_mesh(W, H, 4, 2, "crossed")
    deep = _homogeneous([Phase("in", 10.0, V), Phase("through", 15.0, V)])
    with pytest.raises(ProtocolError, match="'through'.*deep"):
        deep.check_against(Body(mesh, THICK, RHO))
    # force step with the plate off the body: a run-time error naming the step and time
    off = _homogeneous([Phase("up", 1.0, -V), Phase("creep", 1.0, plate_force=1.0)])
    with pytest.raises(ProtocolError, match="'creep'.*t = 1 s.*move step"):
        simulate(Body(mesh, THICK, RHO), CLAY, GAMMA, off, SolverOptions(dt=0.1))
    ph = push_hold_release(V, 1.0, 1.0, 1.0, W, W / 2)
    assert ph.require_push_hold() is ph
    with pytest.raises(ProtocolError, match="push-hold"):
        _homogeneous(_moves(SCHEDULE)).require_push_hold()
    p = _homogeneous(_moves(SCHEDULE))
    assert np.allclose(p.phase_end_times, np.cumsum([d for d, _ in SCHEDULE]))
    assert p.plate_displacement(np.array([0.0, 5.0, 12.5, 30.0])) == pytest.approx(
        [0.0, 5e-3, 2.5e-3, 8e-3])


def test_plate_above_the_body_no_contact_until_it_meets_the_surface():
    """The plate starts 1 mm above the top (a move up first) and comes down: no force until it
    reaches the top (t = 2 s on the way down), then the 1D force of the compression since."""
    mesh = rectangle_mesh(W, H, 6, 3, "crossed")
    schedule = [(1.0, -V), (3.0, V), (2.0, 0.0)]
    res = simulate(Body(mesh, THICK, RHO), CLAY, GAMMA, _homogeneous(_moves(schedule)))
    stress, events = contact_1d(CLAY, H, schedule, start_on=False)
    assert events and events[0][0] == pytest.approx(2.0, abs=1e-6)  # 1D: meets it at t = 2 s
    exact = G_HOM * stress(res.time)[0]
    assert np.abs(res.plate_force - exact).max() < 1e-3 * exact.max()
    assert np.all(res.plate_force[(res.time > 1e-9) & (res.time < 2.0 - 1e-9)] == 0.0)
    assert _edges(res)[1] == pytest.approx(2.0, abs=1e-3)


def test_bilateral_push_hold_on_the_contact_path_matches_the_classic_path():
    """The same push-hold-release run unilateral (contact path) and bilateral (classic path):
    the plate never pulls, so the forces agree (1e-6 of the peak, fixed steps)."""
    mesh = rectangle_mesh(W, H, 6, 3, "crossed")
    base = push_hold_release(V, 5.0, 10.0, 5.0, W / 3, W / 2)
    runs = [simulate(Body(mesh, THICK, RHO), CLAY, GAMMA, replace(base, unilateral=u),
                     SolverOptions(dt=0.02)) for u in (False, True)]
    f0 = runs[0].plate_force
    assert np.abs(runs[1].force_at(runs[0].time) - f0).max() < 1e-6 * f0.max()
    assert np.all(np.isnan(runs[0].plate_position[runs[0].time > 15.0 + 1e-9]))
    assert runs[0].plate_position[runs[0].time <= 15.0].max() == pytest.approx(5 * V)
