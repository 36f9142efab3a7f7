"""Fields of the finite-strain law at material points: what a stored state means in a picture.

Given a point's deformation gradient F, its internal variables s (the state layout of
:mod:`rheosim.physics.finite_strain`: C_v⁻¹ of every Maxwell branch, then the dashpot's
Green–Lagrange strain E) and the dashpot's strain rate Ė, :func:`point_fields` returns the
spatial tensors a viewer shows, as full 3 × 3 arrays (x, y in the plane, z out of it — the
hoop direction of an axisymmetric section):

* ``deformation_gradient`` F and ``volume_ratio`` J = det F;
* ``strain``: the Hencky (logarithmic, "true") strain ln V = ½ ln b, b = F Fᵀ — at small
  strain the linear strain ε of the small-strain engine, so the two exports read alike;
* ``stress``: the Cauchy stress σ = τ/J of the whole model, the sum of
* ``stress_branch<i>`` = τ(b_e,i)/J of Maxwell branch i with its elastic left Cauchy–Green
  tensor ``elastic_b_branch<i>`` b_e,i = F C_v,i⁻¹ Fᵀ (the branch's state: 1 when relaxed),
  ``stress_spring`` τ(F Fᵀ)/J and ``stress_dashpot`` F S_d Fᵀ/J with S_d = c_d C1:Ė.

Plane stress: F_zz is not in the displacement; it is the stretch that makes σ_zz = 0 —
from the dashpot's stored E_zz (F_zz = √(1 + 2 E_zz), exact: the state holds E of the
current F) or, without a dashpot, by solving P_zz = 0 with the state frozen
(:func:`rheosim.physics.finite_strain.plane_stress_response` at β = 0, the law's elastic
response: no rate enters).

Pure functions of arrays, SI units (Pa, 1, 1/s); nothing here knows of meshes or files.
"""

from __future__ import annotations

import numpy as np

from rheosim.errors import ModelError
from rheosim.physics import _finite_kernels as kern
from rheosim.physics._finite_derived import plane_stress_response
from rheosim.physics._finite_law import FiniteLaw

#: the order of the fields of :func:`point_fields` before the per-part ones
BASE_FIELDS = ("deformation_gradient", "volume_ratio", "strain", "stress")


def field_names(law: FiniteLaw) -> tuple[str, ...]:
    """The names :func:`point_fields` returns for ``law``, in order."""
    names = list(BASE_FIELDS)
    for i in range(law.n_branches):
        names += [f"stress_branch{i + 1}", f"elastic_b_branch{i + 1}"]
    if law.model.spring > 0:
        names.append("stress_spring")
    if law.has_dashpot:
        names.append("stress_dashpot")
    return tuple(names)


def _tensor(sym) -> np.ndarray:
    """(n, 3, 3) from symmetric components (xx, yy, zz, xy)."""
    xx, yy, zz, xy = (np.asarray(c, dtype=float) for c in sym)
    out = np.zeros((xx.shape[0], 3, 3))
    out[:, 0, 0], out[:, 1, 1], out[:, 2, 2] = xx, yy, zz
    out[:, 0, 1] = out[:, 1, 0] = xy
    return out


def hencky_strain(f: np.ndarray) -> np.ndarray:
    """ln V = ½ ln(F Fᵀ), (n, 3, 3), for f (n, 5) = (F_xx, F_xy, F_yx, F_yy, F_zz): the in-plane
    block by its eigen-decomposition (symmetric positive definite), ½ ln F_zz² out of plane."""
    F = [f[:, k] for k in range(5)]
    bxx, byy, bzz, bxy = kern.left_cauchy_green(F)
    block = np.empty((f.shape[0], 2, 2))
    block[:, 0, 0], block[:, 1, 1] = bxx, byy
    block[:, 0, 1] = block[:, 1, 0] = bxy
    lam, q = np.linalg.eigh(block)
    log_block = np.einsum("nij,nj,nkj->nik", q, 0.5 * np.log(lam), q)
    out = np.zeros((f.shape[0], 3, 3))
    out[:, :2, :2] = log_block
    out[:, 2, 2] = np.log(np.abs(f[:, 4]))
    return out


def plane_stress_stretch(law: FiniteLaw, f_in: np.ndarray, s: np.ndarray) -> np.ndarray:
    """F_zz (n,) of a plane-stress point at in-plane f_in (n, 4) and state s (module docstring)."""
    if law.has_dashpot:
        e_zz = s[:, 4 * law.n_branches + 2]
        return np.sqrt(1.0 + 2.0 * e_zz)
    return plane_stress_response(law, f_in, s, 0.0)[1]


def point_fields(law: FiniteLaw, f: np.ndarray, s: np.ndarray,
                 dashpot_rate: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """The fields of :data:`field_names` at n points (module docstring).

    Parameters
    ----------
    law : the law in force (for dual moduli the phase's: viscosities only move the state).
    f : (n, 5) deformation gradients (F_xx, F_xy, F_yx, F_yy, F_zz), F_zz the section's.
    s : (n, S) internal variables in the law's layout.
    dashpot_rate : (n, 4) Ė (xx, yy, zz, xy) in 1/s, required when the law has a dashpot.

    Returns
    -------
    name → (n, 3, 3) tensors in Pa (stresses) or 1, and ``volume_ratio`` (n,).
    """
    f, s = np.asarray(f, dtype=float), np.asarray(s, dtype=float)
    n = f.shape[0]
    if f.shape != (n, 5) or s.shape != (n, law.state_size):
        raise ModelError(f"point fields need f (n, 5) and s (n, {law.state_size}), got "
                         f"{f.shape} and {s.shape}")
    if law.has_dashpot and (dashpot_rate is None or np.shape(dashpot_rate) != (n, 4)):
        raise ModelError("a law with a dashpot needs its strain rate (n, 4) for the fields")
    F = [f[:, k] for k in range(5)]
    J = (F[0] * F[3] - F[1] * F[2]) * F[4]
    if not np.all(J > 0):
        raise ModelError("point fields need det F > 0 at every point")
    lam1, mu1 = law.lame_per_modulus
    w, mr = law.stiffening.w, law.stiffening.mooney_rivlin
    parts: dict[str, np.ndarray] = {}
    total = np.zeros((n, 3, 3))
    for i, E in enumerate(law.model.E):
        _, be = kern.elastic_b(F, [s[:, 4 * i + k] for k in range(4)])
        sigma = _tensor(kern.kirchhoff(be, mu1 * E, lam1 * E, w, mr)) / J[:, None, None]
        parts[f"stress_branch{i + 1}"], parts[f"elastic_b_branch{i + 1}"] = sigma, _tensor(be)
        total += sigma
    if law.model.spring > 0:
        Es = law.model.spring
        b = kern.left_cauchy_green(F)
        parts["stress_spring"] = _tensor(kern.kirchhoff(b, mu1 * Es, lam1 * Es, w, mr)) \
            / J[:, None, None]
        total += parts["stress_spring"]
    if law.has_dashpot:
        rate = np.asarray(dashpot_rate, dtype=float)
        tr = lam1 * (rate[:, 0] + rate[:, 1] + rate[:, 2])
        c = law.model.dashpot
        S = _tensor((c * (tr + 2 * mu1 * rate[:, 0]), c * (tr + 2 * mu1 * rate[:, 1]),
                     c * (tr + 2 * mu1 * rate[:, 2]), c * (2 * mu1 * rate[:, 3])))
        Fm = deformation_gradient_tensor(f)
        parts["stress_dashpot"] = np.einsum("nij,njk,nlk->nil", Fm, S, Fm) / J[:, None, None]
        total += parts["stress_dashpot"]
    out = {"deformation_gradient": deformation_gradient_tensor(f), "volume_ratio": J,
           "strain": hencky_strain(f), "stress": total, **parts}
    return {name: out[name] for name in field_names(law)}


def deformation_gradient_tensor(f: np.ndarray) -> np.ndarray:
    """(n, 3, 3) F from its components (n, 5) = (F_xx, F_xy, F_yx, F_yy, F_zz)."""
    out = np.zeros((f.shape[0], 3, 3))
    out[:, 0, 0], out[:, 0, 1], out[:, 1, 0], out[:, 1, 1] = f[:, 0], f[:, 1], f[:, 2], f[:, 3]
    out[:, 2, 2] = f[:, 4]
    return out
