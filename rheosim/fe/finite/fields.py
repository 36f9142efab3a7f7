"""Element fields of a finite-strain run: a stored state as the tensors a viewer shows.

One integration point per triangle, so every field is cell data: the deformation gradient
f = f₀ + G u_e of the element (rheosim.fe.finite.kinematics; plane stress: F_zz from σ_zz = 0,
:func:`rheosim.physics.finite_fields.plane_stress_stretch`) and the law's point fields there
(:func:`rheosim.physics.finite_fields.point_fields`: F, J, Hencky strain, Cauchy stress of the
model and of each part, each branch's b_e). Fed by the engine's output events
(:class:`rheosim.fe.finite.solver.StateOutput`) or by the states a results file stores.
"""

from __future__ import annotations

import numpy as np

from rheosim.fe.finite.kinematics import Kinematics, deformation_gradient
from rheosim.physics.finite_fields import BASE_FIELDS, plane_stress_stretch, point_fields


def dashpot_rate(law, s_rate: np.ndarray) -> np.ndarray | None:
    """The dashpot's block of the state rate, Ė (n_el, 4) in 1/s (None without a dashpot)."""
    if not law.has_dashpot:
        return None
    k = 4 * law.n_branches
    return np.asarray(s_rate)[:, k:k + 4]


def element_fields(kin: Kinematics, law, u: np.ndarray, s: np.ndarray,
                   rate: np.ndarray | None) -> dict[str, np.ndarray]:
    """The point fields of every element at displacement u (n_dof,) in m, internal variables
    s (n_el, S) and dashpot strain rate ``rate`` (n_el, 4) in 1/s (None without a dashpot).
    ``law``: one FiniteLaw, or ((elements, FiniteLaw), …) of a body with regions (each set's
    variables the first columns of s: rheosim.fe.finite.regions); a field one region lacks
    (a branch it does not have) is NaN there."""
    f = deformation_gradient(kin, np.asarray(u, dtype=float).reshape(-1))
    parts = ((np.arange(kin.n_elements), law),) if not isinstance(law, tuple) else law
    answers = []
    for el, part in parts:
        fe, se = f[el], np.asarray(s)[el, :part.state_size]
        if kin.plane_stress:
            fe[:, 4] = plane_stress_stretch(part, fe[:, :4], se)
        answers.append((el, point_fields(part, fe, se,
                                         None if rate is None or not part.has_dashpot
                                         else np.asarray(rate)[el])))
    if len(answers) == 1:
        return answers[0][1]
    names = field_order([a for _, a in answers])
    out = {}
    for name in names:
        shape = next(a[name].shape[1:] for _, a in answers if name in a)
        out[name] = np.full((kin.n_elements, *shape), np.nan)
        for el, a in answers:
            if name in a:
                out[name][el] = a[name]
    return out


def field_order(answers: list[dict]) -> list[str]:
    """The union of the field names of several regions' answers, in point_fields' order:
    the base fields, then the branches in their number, spring, dashpot."""
    names = {n for a in answers for n in a}

    def key(name: str):
        if name in BASE_FIELDS:
            return (0, BASE_FIELDS.index(name), "")
        if name.startswith(("stress_branch", "elastic_b_branch")):
            digits = name.rsplit("branch", 1)[1]
            return (1, int(digits), name.startswith("elastic"))
        return (2, {"stress_spring": 0, "stress_dashpot": 1}.get(name, 2), name)

    return sorted(names, key=key)


def dashpot_rates(parts, s_rate: np.ndarray) -> np.ndarray | None:
    """The dashpots' Ė (n_el, 4) in 1/s of a body's ((elements, FiniteLaw), …): each part's
    block of its state rate, 0 where a part has none (None when no part has a dashpot)."""
    if not any(law.has_dashpot for _, law in parts):
        return None
    out = np.zeros((np.asarray(s_rate).shape[0], 4))
    for el, law in parts:
        if law.has_dashpot:
            out[el] = dashpot_rate(law, np.asarray(s_rate)[el])
    return out
