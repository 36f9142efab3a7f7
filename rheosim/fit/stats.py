"""Least-squares statistics shared by the fits: covariance, intervals, information criteria.

For a least-squares objective S(θ) = Σ_k r_k(θ)² with independent Gaussian errors of common
variance σ², the estimator's covariance is, to first order, σ² (JᵀJ)⁻¹ with J = ∂r/∂θ at the
optimum, and σ² is estimated by s² = S(θ̂)/(N − p) (N residuals, p free parameters). A linear
equality constraint Cᵀθ = const is handled by restricting the normal matrix to the constraint's
null space Z: Cov = s² Z (Zᵀ JᵀJ Z)⁻¹ Zᵀ.

The fits work in log parameters (well scaled), so J is taken with respect to log θ; the natural
parameters' covariance follows by the delta method, Cov(θ) = diag(θ) Cov(log θ) diag(θ).
"""

from __future__ import annotations

import numpy as np

#: an eigenvalue of the column-scaled information matrix at most this share of the largest is
#: an undetermined direction (infinite variance): below 1/COND_POOR (1e-14, fit_checks), so a
#: fit with one is also called poor for its singular matrix
SINGULAR_RCOND = 1e-15
#: a parameter whose unit vector has more than this squared share in undetermined directions
#: is undetermined (round-off leaves ~1e-30 in the others)
UNDETERMINED_SHARE = 1e-12


def covariance_log(
    jac_log: np.ndarray, cost: float, constraint: np.ndarray | None = None
) -> np.ndarray:
    """Covariance of log parameters from the residual Jacobian.

    Parameters
    ----------
    jac_log : (N, p) Jacobian of the residuals (same units as the residuals) w.r.t. log θ.
    cost : S(θ̂) = Σ r², residual units squared.
    constraint : optional (p,) vector C; the parameters obey Cᵀ δlogθ = 0 (one linear constraint).

    Returns
    -------
    (p, p) covariance of log θ (dimensionless). A direction the data do not determine (an
    eigenvalue of the column-scaled JᵀJ at most SINGULAR_RCOND of the largest, or a zero
    column: a layer on its search bound) has infinite variance: every parameter with a share
    in it gets an infinite variance (and no covariance with the others) — a pseudo-inverse
    gave such a parameter zero variance, a standard error of 1e-19 of its value beside a
    singular information matrix.
    """
    n_res, p = jac_log.shape
    p_free = p - (0 if constraint is None else 1)
    dof = max(n_res - p_free, 1)
    s2 = cost / dof
    if constraint is None:
        Z = np.eye(p)
    else:
        # Orthonormal basis of the null space of Cᵀ.
        _, _, vt = np.linalg.svd(np.atleast_2d(constraint))
        Z = vt[1:].T
    # Scale columns before inverting so that the pseudo-inverse threshold is meaningful.
    JZ = jac_log @ Z
    scale = np.linalg.norm(JZ, axis=0)
    scale[scale == 0.0] = 1.0
    zero = np.linalg.norm(JZ, axis=0) == 0.0
    normal = (JZ / scale).T @ (JZ / scale)
    w, V = np.linalg.eigh(normal)
    dropped = w <= SINGULAR_RCOND * max(float(w.max(initial=0.0)), 0.0)
    inv_w = np.where(dropped, 0.0, 1.0 / np.where(dropped, 1.0, w))
    inv = (V * inv_w) @ V.T / np.outer(scale, scale)
    cov = s2 * (Z @ inv @ Z.T)
    # the parameters with a share in an undetermined direction (or a zero column)
    share = (Z @ V[:, dropped]) ** 2 if dropped.any() else np.zeros((Z.shape[0], 0))
    lost = share.sum(axis=1) > UNDETERMINED_SHARE if share.size else np.zeros(Z.shape[0], bool)
    if constraint is None:
        lost |= zero
    return _undetermined(cov, lost)


def _undetermined(cov: np.ndarray, lost: np.ndarray) -> np.ndarray:
    """``cov`` with the ``lost`` parameters' variances ∞ and their covariances 0 (in place)."""
    if lost.any():
        cov[lost, :] = 0.0
        cov[:, lost] = 0.0
        cov[lost, lost] = np.inf
    return cov


def linear_covariance(T: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """T Cov Tᵀ for a covariance whose undetermined parameters have infinite variance (and no
    covariance: :func:`covariance_log`): a combination that involves one (T_ij ≠ 0) is
    undetermined too, the others are T's map of the finite part (0 · ∞ would make them NaN)."""
    T = np.atleast_2d(np.asarray(T, dtype=float))
    cov = np.asarray(cov, dtype=float)
    lost = ~np.isfinite(np.diag(cov))
    if not lost.any():
        return T @ cov @ T.T
    finite = np.where(np.outer(~lost, ~lost), cov, 0.0)
    return _undetermined(T @ finite @ T.T, np.any(T[:, lost] != 0.0, axis=1))


def covariance_from(correlation_matrix: np.ndarray, sd: np.ndarray) -> np.ndarray:
    """The covariance of standard deviations ``sd`` (∞: undetermined) and their correlations."""
    sd = np.asarray(sd, dtype=float)
    lost = ~np.isfinite(sd)
    finite_sd = np.where(lost, 0.0, sd)
    cov = np.asarray(correlation_matrix, dtype=float) * np.outer(finite_sd, finite_sd)
    return _undetermined(cov, lost)


def natural_covariance(values: np.ndarray, cov_log: np.ndarray) -> np.ndarray:
    """Delta method: Cov(θ) = diag(θ) Cov(log θ) diag(θ)."""
    values = np.asarray(values, dtype=float)
    return cov_log * np.outer(values, values)


def information_condition(J: np.ndarray) -> float:
    """Condition number of the column-scaled information matrix JᵀJ (inf when singular), J the
    (N, p) Jacobian of the scaled residuals."""
    norms = np.linalg.norm(J, axis=0)
    if np.any(norms == 0.0):
        return float("inf")
    sv = np.linalg.svd(J / norms, compute_uv=False)
    return float((sv[0] / sv[-1]) ** 2) if sv[-1] > 0 else float("inf")


def correlation(cov: np.ndarray) -> np.ndarray:
    """Correlation matrix of a covariance matrix (zero-variance rows give 0 off-diagonal)."""
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    denom = np.outer(sd, sd)
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = np.where(denom > 0.0, cov / denom, 0.0)
    np.fill_diagonal(corr, 1.0)
    return corr


def t_quantile(dof: int, level: float = 0.95) -> float:
    """Two-sided Student-t quantile for a ``level`` confidence interval with ``dof`` degrees."""
    # scipy.special's inverse Student-t CDF: the same numbers as scipy.stats.t.ppf without
    # importing scipy.stats (0.6 s of a 3 s fit-shape process)
    from scipy.special import stdtrit

    return float(stdtrit(max(int(dof), 1), 0.5 + level / 2.0))


def information_criteria(cost: float, n: int, k: int) -> tuple[float, float]:
    """AIC and BIC of a Gaussian least-squares fit (additive constants dropped).

    AIC = N ln(S/N) + 2k, BIC = N ln(S/N) + k ln N, with S the sum of squared residuals, N the
    number of samples and k the number of free parameters. Only differences between models fitted
    to the same data mean anything.
    """
    base = n * np.log(max(cost, np.finfo(float).tiny) / n)
    return float(base + 2 * k), float(base + k * np.log(n))


def log_interval(values: np.ndarray, se: np.ndarray, q: float) -> tuple[np.ndarray, np.ndarray]:
    """Interval built in log space: exp(log θ ± q·se/θ) (se/θ = delta-method SE of log θ).

    Always within (0, ∞) for θ > 0 and asymmetric in natural units, as the fit variables are
    log θ. θ ≤ 0 or an infinite SE gives (0, inf); an upper end past the float range gives inf.
    """
    v = np.asarray(values, dtype=float)
    se = np.asarray(se, dtype=float)
    pos = (v > 0) & np.isfinite(se)
    with np.errstate(divide="ignore"):
        lv = np.where(pos, np.log(np.where(pos, v, 1.0)), 0.0)
    half = np.where(pos, q * np.where(pos, se, 0.0) / np.where(pos, v, 1.0), 0.0)
    big = np.log(np.finfo(float).max)
    low = np.where(pos, np.exp(np.clip(lv - half, -big, big)), 0.0)
    high = np.where(pos & (lv + half < big), np.exp(np.minimum(lv + half, big)), np.inf)
    return low, high


def widened(values, low, high, q: float, rel) -> tuple[np.ndarray, np.ndarray]:
    """An interval [low, high] of θ > 0 widened by an independent relative standard
    uncertainty ``rel`` (of a fixed input, e.g. g or its mesh) in log space: each side's log
    half-width h becomes √(h² + (q·rel)²); an open side (0 or inf) stays open. For a Wald
    interval (h = q·SE/θ) this is exp(log θ ± q·√((SE/θ)² + rel²)); for a profile-likelihood
    one it keeps the asymmetry the misfit gave it."""
    v = np.asarray(values, dtype=float)
    low, high = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
    extra = q * np.broadcast_to(np.asarray(rel, dtype=float), v.shape)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        h_lo = np.where((low > 0) & (v > 0), np.log(v / low), np.inf)
        h_hi = np.where(np.isfinite(high) & (v > 0), np.log(high / v), np.inf)
        lo = np.where(np.isfinite(h_lo), v * np.exp(-np.hypot(h_lo, extra)), 0.0)
        hi = np.where(np.isfinite(h_hi), v * np.exp(np.hypot(h_hi, extra)), np.inf)
    return lo, hi


def noise_level(y, order: int = 1) -> float:
    """Robust noise SD of a sampled curve: 1.4826 · MAD of its differences of ``order`` 1 or 2,
    divided by √2 or √6.

    For white noise of SD s on a curve smooth on the sampling scale, the first differences have
    SD s√2, the second s√6, and the MAD (× 1.4826, Gaussian consistency) ignores the curve's
    own jumps. Second differences also ignore a piecewise-linear curve's slopes (a plate path
    sampled coarsely: zero noise, where the first differences would take the slope changes
    between strokes for noise).
    """
    d = np.diff(np.asarray(y, dtype=float), n=order)
    if d.size < 2:
        return 0.0
    scale = np.sqrt(2.0) if order == 1 else np.sqrt(6.0)
    return float(1.4826 * np.median(np.abs(d - np.median(d))) / scale)


#: The named RMSE definitions every command reports (one per observable and sample set): the
#: key is what is compared over which samples; the label is what summaries and reports print.
RMSE_NAMES = {
    "force-fit": "force RMSE over the fitted samples",
    "position-fit": "plate-position RMSE over the fitted samples",
    "force-run": "force RMSE over the whole run (simulation vs experiment)",
    "force-release": "force RMSE up to release",
    "recovery-history": "residual-depth RMSE over the recovery history",
}


def rmse(model, data=None) -> float:
    """Root-mean-square error √(mean((model − data)²)) (``data`` None: of the residuals
    ``model``), in their unit; NaN for no samples.

    The one RMSE of the fits and commands: each caller samples its model at the data's own
    times (the fits: their forward model; an FE run: ``SimulationResult.force_at``, its BDF2
    interpolant) and names the result with a key of :data:`RMSE_NAMES`.
    """
    r = np.asarray(model, dtype=float)
    if data is not None:
        r = r - np.asarray(data, dtype=float)
    if r.size == 0:
        return float("nan")
    return float(np.sqrt(np.mean(r * r)))
