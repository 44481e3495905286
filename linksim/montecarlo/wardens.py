"""The warden's detector under the four models of docs/model.md §10, and their exact references.

Notation (per slot, at the warden's true position): a = |h_RW|² (relay -> warden, LoS),
b = P_S |h̄_SW|² (mean received source power), A = P̂ a (the jamming power range at W),
λ = b / A, σ² the noise power, P_J ~ U[0, P̂]. The warden's received power is
T_W = P_J a + σ² under H0 and P_J a + b' + σ² under H1 (``T_W``), where b' = b for the
mean-channel detector and b' = b X, X = |ζ|² ~ Exp(1), under block fading.

- ``paper``: infinite samples, mean channel, threshold τ* = σ² + A.
- ``instantaneous``: infinite samples, block fading known to the warden. τ* = σ² + A is still
  optimal in every block (any τ in [σ² + bX, σ² + A] is), so the per-block DEP is
  max(0, 1 - λX).
- ``finite``: n samples per decision; the statistic (1/n)Σ|y_i|² given the power p is
  Gamma(n, p/n); the threshold minimizes the exact finite-n error curve.
- ``noise-uncertainty``: infinite samples, the warden's noise power is σ² 10^{U/10},
  U ~ U[-ρ, ρ] dB, unknown to it; the threshold minimizes the error averaged over U.

The simulation kernels (in :mod:`linksim.montecarlo.kernels`) draw these quantities; the
functions here give the exact values the tests compare the simulation against and the
thresholds the simulated warden uses.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy import special

from planner import model

#: Gauss–Legendre nodes per panel of the exact error integrals.
_GL_ORDER = 24
_GL_X, _GL_W = np.polynomial.legendre.leggauss(_GL_ORDER)


@dataclass(frozen=True)
class WardenModel:
    """One warden model; ``samples`` for ``finite``, ``rho_dB`` for ``noise-uncertainty``."""

    name: str
    samples: int | None = None
    rho_dB: float | None = None

    @property
    def label(self) -> str:
        if self.name == "finite":
            return f"finite(n={self.samples})"
        if self.name == "noise-uncertainty":
            return f"noise-uncertainty(rho={self.rho_dB:g} dB)"
        return self.name

    def as_dict(self) -> dict:
        return {key: value for key, value in asdict(self).items() if value is not None}


# ---------------------------------------------------------------------------- paper / instantaneous
def infinite_sample_threshold(a, P_J_max, sigma2):
    """τ* = σ² + P̂ a, W: optimal for the infinite-sample warden whatever the signal power
    (docs/model.md §10; the upper end of the paper's optimal interval [z2, z1])."""
    return sigma2 + P_J_max * np.asarray(a, dtype=float)


def block_detection_error(signal_power, a, P_J_max):
    """Per-block DEP of the τ* detector given the block's received source power, clip(1 - b'/(P̂a), 0, 1).

    P_FA = P(P_J a > P̂ a) = 0 and P_MD = P(P_J a + b' < P̂ a) = P(P_J < P̂ - b'/a) for
    P_J ~ U[0, P̂]: the error probability over the jamming draw, conditional on the block.
    """
    # DEP* with the block's received source power in place of P_S |h̄_SW|²
    return model.detection_error_probability(signal_power, 1.0, a, P_J_max)


def instantaneous_mean_dep(lam):
    """E_X[max(0, 1 - λX)] = 1 - λ(1 - e^{-1/λ}) for X ~ Exp(1) (docs/model.md §10); 1 at λ = 0."""
    lam = np.asarray(lam, dtype=float)
    with np.errstate(divide="ignore", over="ignore"):
        return np.where(lam > 0, 1.0 - lam * -np.expm1(-1.0 / np.where(lam > 0, lam, 1.0)), 1.0)


def instantaneous_outage(lam, eps):
    """Per-block covert outage P(max(0, 1 - λX) < 1 - ε) = P(X > ε/λ) = e^{-ε/λ} (docs/model.md §10)."""
    lam = np.asarray(lam, dtype=float)
    with np.errstate(divide="ignore"):
        return np.where(lam > 0, np.exp(-eps / np.where(lam > 0, lam, 1.0)), 0.0)


# ---------------------------------------------------------------------------- exact integrals
def _integrate_unit(f, breakpoints):
    """∫_0^1 f(u) du by Gauss–Legendre panels split at ``breakpoints`` (vectorized ``f``)."""
    edges = np.unique(np.clip(np.concatenate([np.linspace(0.0, 1.0, 33), breakpoints]), 0.0, 1.0))
    lo, hi = edges[:-1], edges[1:]
    half = 0.5 * (hi - lo)
    nodes = (0.5 * (hi + lo))[:, None] + half[:, None] * _GL_X[None, :]
    return float(np.sum(half[:, None] * _GL_W[None, :] * f(nodes)))


def _transition_points(center, width):
    return center + width * np.array([-40, -20, -12, -8, -5, -3, -2, -1, -0.5, 0, 0.5, 1, 2, 3, 5, 8, 12, 20, 40])


def finite_sample_errors(tau, samples, a, b, P_J_max, sigma2):
    """(P_FA, P_MD) of the n-sample radiometer with threshold ``tau`` (W), exact.

    Given P_J, the statistic (1/n)Σ|y_i|² is Gamma(n, p/n) with p = P_J a + σ² (H0) or
    P_J a + b + σ² (H1): P_FA = E[Q(n, nτ/p0)], P_MD = E[P(n, nτ/p1)] with P_J ~ U[0, P̂]
    (regularized incomplete gamma functions; the expectation by Gauss–Legendre panels refined
    where the integrands switch).
    """
    A = P_J_max * a
    n = float(samples)
    width = max(tau / (A * np.sqrt(n)), 1e-12)

    def fa(u):
        return special.gammaincc(n, n * tau / (A * u + sigma2))

    def md(u):
        return special.gammainc(n, n * tau / (A * u + b + sigma2))

    p_fa = _integrate_unit(fa, _transition_points((tau - sigma2) / A, width))
    p_md = _integrate_unit(md, _transition_points((tau - b - sigma2) / A, width))
    return p_fa, p_md


#: Thresholds whose DEP is within this of the minimum count as optimal (see _minimize_on_grid).
OPTIMAL_DEP_TOLERANCE = 1e-10


def _minimize_on_grid(errors, grid):
    """Minimize DEP = P_FA + P_MD over thresholds: grid, bounded Brent around the best grid
    point, then an end of the optimal stretch (thresholds within OPTIMAL_DEP_TOLERANCE of the
    minimum). Returns (threshold, DEP).

    With a uniform jammer the error curve has a flat optimal stretch (exactly flat for infinite
    samples, docs/model.md §10). Every threshold on it is optimal for the warden, but its ends
    (P_FA ≈ 0 or P_MD ≈ 0, like the paper's τ*) give the simulated DEP the smallest variance;
    the end with the smaller binomial variance is used. The tolerance costs the warden at most
    1e-10 of DEP.
    """
    def dep(t):
        return sum(errors(t))

    from scipy import optimize  # only the finite and noise-uncertain wardens search a threshold

    values = np.array([dep(t) for t in grid])
    i = int(np.argmin(values))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    best_t, best_v = float(grid[i]), float(values[i])
    if hi > lo:
        res = optimize.minimize_scalar(dep, bounds=(lo, hi), method="bounded",
                                       options={"xatol": 1e-12 * hi})
        if res.fun < best_v:
            best_t, best_v = float(res.x), float(res.fun)
    level = best_v + OPTIMAL_DEP_TOLERANCE

    def stretch_end(direction):
        inside = np.flatnonzero((values <= level) & (direction * (grid - best_t) >= 0))
        if not len(inside):
            return best_t
        j = int(inside[-1] if direction > 0 else inside[0])
        k = j + direction
        if not 0 <= k < len(grid):
            return float(grid[j])
        t_in = float(grid[j]) if direction * (grid[j] - best_t) >= 0 else best_t
        t_out = float(grid[k])
        for _ in range(32):  # bisection for the end of the optimal stretch (to 2^-32 of a grid step)
            mid = 0.5 * (t_in + t_out)
            if dep(mid) <= level:
                t_in = mid
            else:
                t_out = mid
        return t_in

    def variance(t):
        fa, md = errors(t)
        return fa * (1 - fa) + md * (1 - md)

    candidates = [best_t, stretch_end(+1), stretch_end(-1)]
    t = min(candidates, key=variance)
    return t, float(dep(t))


def finite_sample_optimum(samples, a, b, P_J_max, sigma2):
    """Threshold τ_n (W) minimizing the exact n-sample DEP, and that DEP (a numerical search
    over a geometric grid then bounded Brent refinement)."""
    A = P_J_max * a
    top = (A + b + sigma2) * (1.0 + 30.0 / np.sqrt(samples))
    grid = np.geomspace(max(sigma2, 1e-6 * A) * 0.5, top, 64)

    return _minimize_on_grid(lambda t: finite_sample_errors(t, samples, a, b, P_J_max, sigma2), grid)


def noise_uncertainty_errors(tau, rho_dB, a, b, P_J_max, sigma2):
    """(P_FA, P_MD) of the infinite-sample warden whose noise power σ² 10^{U/10}, U ~ U[-ρ, ρ]
    dB, is unknown to it, with threshold ``tau`` (W), exact.

    Given the noise s: P_FA = P(P_J a + s > τ) = clip(1 - (τ - s)/A, 0, 1) and
    P_MD = clip((τ - b - s)/A, 0, 1); averaged over U by Gauss–Legendre panels split where
    the clips switch.
    """
    A = P_J_max * a

    def noise(u):  # u in [0, 1] -> noise power, W
        return sigma2 * 10.0 ** (rho_dB * (2.0 * u - 1.0) / 10.0)

    def u_of(s):
        with np.errstate(divide="ignore", invalid="ignore"):
            return (10.0 * np.log10(np.maximum(s, 1e-300) / sigma2) / rho_dB + 1.0) / 2.0

    kinks = u_of(np.array([tau, tau - A, tau - b, tau - b - A]))
    kinks = kinks[np.isfinite(kinks)]
    p_fa = _integrate_unit(lambda u: np.clip(1.0 - (tau - noise(u)) / A, 0.0, 1.0), kinks)
    p_md = _integrate_unit(lambda u: np.clip((tau - b - noise(u)) / A, 0.0, 1.0), kinks)
    return p_fa, p_md


def noise_uncertainty_optimum(rho_dB, a, b, P_J_max, sigma2):
    """Threshold (W) minimizing the noise-averaged DEP of the noise-uncertain warden, and that DEP."""
    A = P_J_max * a
    s_lo, s_hi = sigma2 * 10.0 ** (-rho_dB / 10.0), sigma2 * 10.0 ** (rho_dB / 10.0)
    grid = np.linspace(s_lo, s_hi + A + b, 96)

    return _minimize_on_grid(lambda t: noise_uncertainty_errors(t, rho_dB, a, b, P_J_max, sigma2), grid)
