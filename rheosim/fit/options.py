"""Option values of the force fits: what to fit (layers, dashpot) and how (multi-start).

Grouped so that every fit takes the test (:class:`rheosim.fe.protocol.Protocol`), the data and
one options value instead of a dozen loose keywords.
"""

from __future__ import annotations

from dataclasses import dataclass

from rheosim.physics.models import ParallelModel


@dataclass(frozen=True)
class FitOptions:
    """Model and multi-start options of the force fit (Eq. 33).

    Parameters
    ----------
    n_layers : number of Maxwell layers n >= 1. dashpot : also fit a parallel dashpot c_d (Eq. 20).
    seed, n_starts : deterministic multi-start (Latin hypercube over the log-rates).
    bounds : (τ_min, τ_max) relaxation-time bounds in s; None = (smallest sample spacing,
        1000 × last sample time).
    initial : optional initial guess (its rates and viscous moduli), tried as an extra start.
    profile : profile-likelihood 95 % intervals for the weakly determined constants
        (``rheosim.fit.profile_likelihood``); False for a fit used only as a start or for its
        cost (delta-method intervals).
    """

    n_layers: int = 2
    dashpot: bool = False
    seed: int = 0
    n_starts: int = 8
    bounds: tuple[float, float] | None = None
    initial: ParallelModel | None = None
    profile: bool = True


@dataclass(frozen=True)
class ForceErrors:
    """Standard uncertainties of the force fit's fixed inputs (all 0 = exact).

    Parameters
    ----------
    g_se : standard error of g in m (``ShapeFit.g_se``).
    viscosity_sum_se : standard error of a fixed Σc in Pa·s (``ShapeFit.viscosity_sum_se``).
    g_mesh_se : mesh standard uncertainty of a continuum g in m (when g did not come from a
        shape fit passed along).
    """

    g_se: float = 0.0
    viscosity_sum_se: float = 0.0
    g_mesh_se: float = 0.0


@dataclass(frozen=True)
class ShapeOptions:
    """Options of the shape fit (γ from the held shape, Σc from the residual shape, Eq. 34).

    Parameters
    ----------
    poisson_bounds : search interval of γ. xatol : absolute tolerance on γ.
    mesh : "continuum" (default), "as-given" or "as-given-unchecked" (``rheosim.fit.shape``).
    marker_tolerance : how far (m) a marker's initial position may lie outside the body and be
        taken as the nearest boundary point; None = from the marker noise.
    levels : the refinement levels (``rheosim.fe.extrapolate.RefinementLevels``) of the
        quasi-static solver, to reuse; None = built by the fit when needed.
    """

    poisson_bounds: tuple[float, float] = (0.0, 0.499)
    xatol: float = 1e-5
    mesh: str = "continuum"
    marker_tolerance: float | None = None
    levels: object | None = None
