"""Test materials of the engine tests (not part of rheosim): analytic, so the engine is checked
against formulas it does not share.

NeoHookean: compressible neo-Hookean hyperelasticity (Bonet & Wood 2008, Eq. 6.28),
    W = μ/2 (I₁ − 3 − 2 ln J) + λ/2 (ln J)²,
    P = μ (F − F⁻ᵀ) + λ ln J F⁻ᵀ,
    A_iJkL = μ δ_ik δ_JL + (μ − λ ln J) F⁻¹_Jk F⁻¹_Li + λ F⁻ᵀ_iJ F⁻ᵀ_kL,
with F the 3×3 block diag((F_xx F_xy; F_yx F_yy), F_zz), μ = E/(2(1+ν)), λ = Eν/((1+ν)(1−2ν)):
in the small-strain limit σ = λ tr ε 1 + 2μ ε, the small engine's 3D Lamé constants.
An optional Kelvin dashpot c (Pa·s) on the Green–Lagrange rate, S_d = c·C₁:Ė (C₁ the unit-E
isotropic tensor), with state E (4 comps: xx, yy, zz, xy) and Ė = (E − E_pred)/β, gives a
viscous test of the internal-variable path.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rheosim.errors import ModelError

IDX = [(0, 0), (0, 1), (1, 0), (1, 1), (2, 2)]


def full(f: np.ndarray) -> np.ndarray:
    """(n, 5) → (n, 3, 3)."""
    F = np.zeros((f.shape[0], 3, 3))
    for k, (i, j) in enumerate(IDX):
        F[:, i, j] = f[:, k]
    return F


def pack(T: np.ndarray) -> np.ndarray:
    """(n, 3, 3) → (n, 5)."""
    return np.stack([T[:, i, j] for i, j in IDX], axis=1)


@dataclass(frozen=True)
class NeoHookean:
    """Compressible neo-Hookean (module docstring); E in Pa, nu (-), dashpot c in Pa·s."""

    E: float
    nu: float
    c: float = 0.0

    @property
    def lame(self) -> tuple[float, float]:
        E, nu = self.E, self.nu
        return E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu))

    @property
    def state_size(self) -> int:
        return 4 if self.c > 0 else 0

    @property
    def shortest_time(self) -> float:
        return self.c / self.E if self.c > 0 else float("inf")

    def initial_state(self, n: int) -> np.ndarray:
        return np.zeros((n, self.state_size))

    def energy(self, f: np.ndarray) -> np.ndarray:
        lam, mu = self.lame
        F = full(f)
        J = np.linalg.det(F)
        return mu / 2 * (np.einsum("nij,nij->n", F, F) - 3 - 2 * np.log(J)) + lam / 2 * np.log(J)**2

    def respond(self, f: np.ndarray, s_pred: np.ndarray, beta: float):
        from rheosim.fe.finite.material import PointResponse

        lam, mu = self.lame
        F = full(f)
        J = np.linalg.det(F)
        if np.any(J <= 0):
            raise ModelError("det F <= 0")
        Fi = np.linalg.inv(F)
        FiT = np.swapaxes(Fi, 1, 2)
        lnJ = np.log(J)
        P = mu * (F - FiT) + lam * lnJ[:, None, None] * FiT
        eye = np.eye(3)
        A4 = (mu * np.einsum("ik,JL->iJkL", eye, eye)[None]
              + (mu - lam * lnJ)[:, None, None, None, None] * np.einsum("nJk,nLi->niJkL", Fi, Fi)
              + lam * np.einsum("niJ,nkL->niJkL", FiT, FiT))
        state = s_pred
        if self.c > 0:
            E_gl = 0.5 * (np.swapaxes(F, 1, 2) @ F - eye)
            e4 = np.stack([E_gl[:, 0, 0], E_gl[:, 1, 1], E_gl[:, 2, 2], E_gl[:, 0, 1]], axis=1)
            state = e4
            if beta > 0:
                Ed = (E_gl - unpack4(s_pred)) / beta
                lam1, mu1 = lam / self.E, mu / self.E
                S = self.c * (lam1 * np.trace(Ed, axis1=1, axis2=2)[:, None, None] * eye
                              + 2 * mu1 * Ed)
                P = P + F @ S
                # d(F S)/dF: δ_ik S_LJ + F_iM dS_MJ/dF_kL, dE_MJ/dF_kL = (F_kM δ_JL + F_kJ δ_ML)/2
                dE = 0.5 * (np.einsum("nkM,JL->nMJkL", F, eye) + np.einsum("nkJ,ML->nMJkL", F, eye))
                dS = (self.c / beta) * (lam1 * np.einsum("MJ,nPPkL->nMJkL", eye, dE)
                                        + 2 * mu1 * dE)
                A4 = A4 + np.einsum("ik,nLJ->niJkL", eye, S) + np.einsum("niM,nMJkL->niJkL", F, dS)
        A = np.stack([np.stack([A4[:, i, j, k, l] for k, l in IDX], axis=1) for i, j in IDX],
                     axis=1)
        return PointResponse(pack(P), A, state)


def unpack4(s: np.ndarray) -> np.ndarray:
    """(n, 4) symmetric (xx, yy, zz, xy) → (n, 3, 3)."""
    T = np.zeros((s.shape[0], 3, 3))
    T[:, 0, 0], T[:, 1, 1], T[:, 2, 2] = s[:, 0], s[:, 1], s[:, 2]
    T[:, 0, 1] = T[:, 1, 0] = s[:, 3]
    return T


def two_bite_tpa(width: float, height: float, strain: float, speed: float, contact: str,
                 floor: str):
    """A two-bite TPA under a platen 1.5 × the body's width: down ``strain`` × height at
    ``speed`` (m/s), back up, a 0.5 s wait, again; unilateral, so the top lifts off and comes
    back (the finite tests' shared protocol)."""
    from rheosim.fe.protocol import Phase, Protocol

    t = strain * height / speed
    return Protocol((Phase("bite1", t, speed), Phase("up1", t, -speed), Phase("wait", 0.5),
                     Phase("bite2", t, speed), Phase("up2", t, -speed)),
                    plate_width=1.5 * width, plate_center=width / 2, contact=contact,
                    floor=floor, unilateral=True)
