"""Finite-strain fields (the engine's output events → rheosim.fe.finite.fields) against the
material-point ODE of homogeneous uniaxial compression to 50 %.

The set-up of tests/fe/finite/test_uniaxial.py: a slip platen over the whole top and a floor on
rollers leave the field homogeneous, F = diag(λ_x, λ_y, λ_z), so every element's exported
fields must be the reference's (rheosim.physics.finite_strain_reference: an ODE in principal
stretches integrated by Radau, no code shared with the law's update, the FE or the fields):
σ_yy, the stretches, and from them F, J and the Hencky strain ln λ. The model has a parallel
dashpot and spring, so the dashpot stress (from the state's rate at the output times, the dense
output's derivative) and plane stress's F_zz from the dashpot state are checked too. Tolerance
2e-4 of the peak stress and 2e-5 in the stretches: the FE's BDF2 local error at rtol 1e-6 (the
force of the same run agrees to 1.4e-5 of its peak there) plus the interpolation between steps
(second order: outputs between steps every 0.25 s). Observed: 1.7e-5 of the peak stress and
3.6e-6 in the stretches (the three sections); without the dashpot's stress the error would be
~450 Pa, 0.01 of the peak.
"""

from __future__ import annotations

import numpy as np
import pytest

from rheosim.fe.finite import simulate_finite
from rheosim.fe.finite.fields import dashpot_rate, element_fields
from rheosim.fe.finite.kinematics import build_kinematics
from rheosim.fe.solver import OutputOptions, SolverOptions
from rheosim.physics.finite_fields import field_names, point_fields
from rheosim.physics.finite_strain import FiniteLaw, Stiffening, cauchy_stress, respond
from rheosim.physics.finite_strain_reference import uniaxial_compression
from rheosim.physics.models import ParallelModel

from .test_uniaxial import PUSH, STRAIN, homogeneous_compression

LAW = FiniteLaw(ParallelModel(E=(2.0e4, 5.0e4), c=(2.0e5, 2.5e4), spring=5e3, dashpot=2e3),
                0.35, Stiffening("mooney-rivlin", 0.3))


def _run(section: str):
    body, protocol = homogeneous_compression(section)
    events = []
    res = simulate_finite(body, lambda i: LAW, protocol, SolverOptions(rtol=1e-6, atol=1e-12),
                          OutputOptions(interval=0.25), state_sink=events.append)
    return body, res, events


@pytest.mark.parametrize("section", ["plane-strain", "axisymmetric", "plane-stress"])
def test_fields_of_homogeneous_compression_match_the_ode(section):
    body, res, events = _run(section)
    assert [e.index for e in events] == list(range(res.output_time.size))
    np.testing.assert_array_equal([e.time for e in events], res.output_time)
    for e, u in zip(events, res.displacement, strict=True):
        np.testing.assert_array_equal(e.u, u.reshape(-1))  # the same stored displacements
    t = res.output_time
    ref = uniaxial_compression(LAW, section,
                               lambda s: 1.0 - STRAIN * np.minimum(s, PUSH) / PUSH, t,
                               # the push's rate at its end: the engine's output at t = PUSH
                               # is the push's last step (the left limit)
                               stretch_rate=lambda s: -STRAIN / PUSH if s <= PUSH else 0.0,
                               breaks=[PUSH])
    kin = build_kinematics(body.mesh, body.section_of)
    peak = np.abs(ref.sigma_yy).max()
    assert peak > 1e3
    for j, e in enumerate(events):
        if j == 0:  # at rest; the reference reports the dashpot's stress just after the start
            continue
        fields = element_fields(kin, e.material.law, e.u, e.s, dashpot_rate(LAW, e.s_rate))
        assert tuple(fields) == field_names(LAW)
        stretch = np.array([ref.stretch_x[j], ref.stretch_y[j], ref.stretch_z[j]])
        F = fields["deformation_gradient"]
        np.testing.assert_allclose(np.diagonal(F, axis1=1, axis2=2),
                                   np.broadcast_to(stretch, (F.shape[0], 3)), atol=2e-5)
        np.testing.assert_allclose(fields["volume_ratio"], stretch.prod(), atol=4e-5)
        np.testing.assert_allclose(np.diagonal(fields["strain"], axis1=1, axis2=2),
                                   np.broadcast_to(np.log(stretch), (F.shape[0], 3)), atol=4e-5)
        sigma = fields["stress"]
        np.testing.assert_allclose(sigma[:, 1, 1], ref.sigma_yy[j], atol=2e-4 * peak)
        # lateral faces free: σ_xx = 0, and σ_zz = 0 in plane stress and axisymmetric
        np.testing.assert_allclose(sigma[:, 0, 0], 0.0, atol=2e-4 * peak)
        if section != "plane-strain":
            np.testing.assert_allclose(sigma[:, 2, 2], 0.0, atol=2e-4 * peak)
        parts = [k for k in fields if k.startswith("stress_") and k != "stress"]
        assert parts == ["stress_branch1", "stress_branch2", "stress_spring", "stress_dashpot"]
        np.testing.assert_allclose(sum(fields[k] for k in parts), sigma, rtol=0,
                                   atol=1e-12 * peak)
    # the dashpot pulls while the plate moves, and nothing once the hold has settled
    last = element_fields(kin, LAW, events[-1].u, events[-1].s,
                          dashpot_rate(LAW, events[-1].s_rate))
    assert np.abs(last["stress_dashpot"]).max() < 1e-3 * peak


def test_point_fields_total_stress_is_the_laws_cauchy_stress():
    """At a state the law's own update made (β > 0 then frozen, β = 0): the fields' total
    stress without a dashpot equals cauchy_stress(f, P) of the law's response with the state
    frozen, and each branch's b_e is F C_v⁻¹ Fᵀ (1 when relaxed)."""
    law = FiniteLaw(ParallelModel(E=(3e4, 6e4), c=(6e5, 3e4), spring=1e4), 0.45,
                    Stiffening("mooney-rivlin", 0.35))
    rng = np.random.default_rng(3)
    n = 7
    f = np.tile([1.0, 0.0, 0.0, 1.0, 1.0], (n, 1)) + 0.2 * rng.standard_normal((n, 5))
    f[:, 4] = np.abs(f[:, 4])
    f[:, 0], f[:, 3] = np.abs(f[:, 0]) + 0.3, np.abs(f[:, 3]) + 0.3
    s0 = np.tile([1.0, 1.0, 1.0, 0.0] * 2, (n, 1))
    s1 = respond(law, f, s0, 0.05).state                    # a flowed state
    P = respond(law, f, s1, 0.0).P                          # its stress, state frozen
    fields = point_fields(law, f, s1)
    expected = cauchy_stress(f, P)
    sigma = fields["stress"]
    got = np.stack([sigma[:, 0, 0], sigma[:, 1, 1], sigma[:, 2, 2], sigma[:, 0, 1]], axis=1)
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-9 * np.abs(expected).max())
    relaxed = point_fields(law, np.tile([1.0, 0.0, 0.0, 1.0, 1.0], (n, 1)), s0)
    np.testing.assert_allclose(relaxed["elastic_b_branch1"], np.broadcast_to(np.eye(3),
                                                                           (n, 3, 3)))
    np.testing.assert_allclose(relaxed["stress"], 0.0, atol=1e-9)
