"""Bootstrap structure detection with backward elimination (paper Sec. IV.C, Eqs. 14–15).

Each elimination step estimates the current model by ELS, giving Ψ, θ̂ and the residuals ε̂.
B bootstrap data sets Z* = Ψθ̂ + ε* (Eq. 14) are formed by resampling ε̂ with replacement, and
re-estimated: with Ψ = QR,

    θ*_b = θ̂ + R⁻¹Qᵀε*_b,     all b at once:  Θ* = θ̂ 1ᵀ + R⁻¹ (Qᵀ E*),  E* = [ε*_1 … ε*_B],

one ``(p × N)(N × B)`` product and one triangular solve from the factorisation the ELS fit already
has (no loop of least-squares solves).  ``Qᵀ E*`` is accumulated over row blocks so ``E*`` is
never stored whole.  The replicates give percentile intervals (Eq. 15) and bootstrap standard
errors; a term whose interval contains zero is insignificant, and backward elimination proceeds
as in :mod:`narmax.selection.elimination`.

Decisions (measured; see ``docs/selection.md``)
-----------------------------------------------
* Noise regressors are held **fixed** within the replicates (``noise_regressors="fixed"``): the
  e-columns of Ψ are those of the final ELS iteration, so all replicates share one factorisation.
* One resampling pattern (the index matrix) is drawn once per detection from the seed and reused
  at every elimination step (common random numbers): step-to-step differences then reflect the
  model change, not fresh Monte-Carlo noise.
* Residuals are centred and rescaled by √(N/(N − p)) before resampling (``residual_scale=
  "rescaled"``), so the bootstrap variance matches σ̂² = RSS/(N − p) instead of RSS/N.
* ``interval="normal"`` (default): the decision at the per-term level uses the bootstrap
  standard error, θ̂ ± z(1 − a/2)·sd*(θ*); ``interval="percentile"`` uses the percentile interval
  at that level, which needs B ≥ 2/a replicates (with the Bonferroni level a = alpha/m that is
  thousands).  The *reported* intervals are always the percentile intervals at level alpha.
* Percentiles use ``np.quantile(..., method=quantile_method)``, default ``"linear"`` (type 7).

Options
-------
interval : {"normal", "percentile"}, default "normal"
quantile_method : str, default "linear"
    Any ``numpy.quantile`` method.
residual_scale : {"rescaled", "centered", "raw"}, default "rescaled"
block_rows : int, default 0 (automatic)
    Rows per block of the replicate product.
correction, removal, preselect, min_rows_per_term, max_iter, tol, residuals
    As for the t test (:mod:`narmax.selection.ttest`).
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
from scipy import stats

from ..errors import ParameterError
from ..regressors import Design
from ._fitter import SubsetFit, SubsetFitter
from .base import SelectionResult, register_method
from .elimination import OptionParser, Significance, per_term_level
from .strategy import run_backward

__all__ = ["BootstrapTester", "as_seed_sequence", "min_replicates", "bootstrap_replicates"]

_QUANTILE_METHODS = (
    "linear",
    "inverted_cdf",
    "averaged_inverted_cdf",
    "closest_observation",
    "interpolated_inverted_cdf",
    "hazen",
    "weibull",
    "median_unbiased",
    "normal_unbiased",
    "lower",
    "higher",
    "midpoint",
    "nearest",
)


def as_seed_sequence(seed) -> np.random.SeedSequence:
    """A :class:`numpy.random.SeedSequence` from an int, a SeedSequence or None (fresh entropy)."""
    if isinstance(seed, np.random.SeedSequence):
        return seed
    if seed is None:
        return np.random.SeedSequence()
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ParameterError(f"seed must be a non-negative integer, a SeedSequence or None; got {seed!r}")
    return np.random.SeedSequence(int(seed))


def min_replicates(level: float) -> int:
    """Smallest B for which a two-sided percentile interval at ``level`` exists: B·level/2 ≥ 1."""
    return int(math.ceil(2.0 / level - 1e-9))


class BootstrapTester:
    """Residual-bootstrap tester of the elimination driver (all B replicates in one product).

    Parameters
    ----------
    fitter : SubsetFitter
    n_bootstrap : int
        Replicates B.
    seed : int, SeedSequence or None
    level : float
        Per-term level of the decision.
    alpha : float
        Level of the reported percentile intervals.
    interval : {"normal", "percentile"}
    quantile_method : str
    residual_scale : {"rescaled", "centered", "raw"}
    block_rows : int
        Rows per block (0 = automatic).
    """

    name = "bootstrap"

    def __init__(
        self,
        fitter: SubsetFitter,
        n_bootstrap: int,
        seed,
        level: float,
        alpha: float,
        *,
        interval: str = "normal",
        quantile_method: str = "linear",
        residual_scale: str = "rescaled",
        block_rows: int = 0,
    ) -> None:
        if isinstance(n_bootstrap, bool) or not isinstance(n_bootstrap, int | np.integer):
            raise ParameterError(f"n_bootstrap must be an integer; got {n_bootstrap!r}")
        b = int(n_bootstrap)
        need = min_replicates(alpha)
        if b < need:
            raise ParameterError(
                f"n_bootstrap={b} is too small to form {100 * (1 - alpha):g}% percentile intervals: "
                f"need at least {need} (B·alpha/2 >= 1)"
            )
        if interval == "percentile" and b < min_replicates(level):
            raise ParameterError(
                f"n_bootstrap={b} is too small for percentile decisions at the per-term level {level:.3g}: "
                f"need at least {min_replicates(level)} (or use interval='normal' or correction='none')"
            )
        self.fitter = fitter
        self.n_bootstrap = b
        self.level = level
        self.alpha = alpha
        self.interval = interval
        self.quantile_method = quantile_method
        self.residual_scale = residual_scale
        self.seed_sequence = as_seed_sequence(seed)
        n = fitter.n
        rng = np.random.default_rng(self.seed_sequence)
        dtype = np.int32 if n < 2**31 else np.int64
        self.idx = rng.integers(0, n, size=(n, b), dtype=dtype)
        self.block_rows = int(block_rows) if block_rows else max(256, (1 << 18) // max(b, 1))
        self.z_crit = float(stats.norm.ppf(1.0 - level / 2.0))
        self.n_evaluations = 0

    def resampling_residuals(self, fit: SubsetFit) -> np.ndarray:
        """Residuals to resample: the fit's LS residuals, centred and rescaled as configured."""
        e = fit.residuals
        if self.residual_scale == "raw":
            return e
        e = e - e.mean()
        if self.residual_scale == "rescaled":
            n = e.shape[0]
            e = e * math.sqrt(n / max(n - fit.k, 1))
        return e

    def _blocks(self, e: np.ndarray) -> Iterator[tuple[slice, np.ndarray]]:
        n = e.shape[0]
        step = self.block_rows
        for s in range(0, n, step):
            rows = slice(s, min(s + step, n))
            yield rows, e[self.idx[rows]]

    def replicates(self, fit: SubsetFit) -> np.ndarray:
        """Bootstrap estimates Θ* (k × B) of the sub-model ``fit`` (fixed noise regressors)."""
        self.n_evaluations += 1
        if fit.k == 0:
            return np.zeros((0, self.n_bootstrap))
        e = self.resampling_residuals(fit)
        qtf = self.fitter.basis_product(fit, self._blocks(e))
        return fit.theta[:, None] + self.fitter.deviations(fit, qtf)

    def __call__(self, fit: SubsetFit) -> Significance:
        ts = self.replicates(fit)
        k = fit.k
        if k == 0:
            z = np.zeros(0)
            return Significance(z, np.zeros(0, bool), z, "asl", z, z, z, {"boot_z": z, "asl": z})
        se = ts.std(axis=1, ddof=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            zval = np.where(se > 0, np.abs(fit.theta) / se, np.inf)
        qm = self.quantile_method
        a = self.alpha
        lo, hi = np.quantile(ts, [a / 2.0, 1.0 - a / 2.0], axis=1, method=qm)
        if self.interval == "percentile":
            dlo, dhi = np.quantile(ts, [self.level / 2.0, 1.0 - self.level / 2.0], axis=1, method=qm)
            significant = (dlo > 0) | (dhi < 0)
        else:
            significant = zval > self.z_crit
        below = np.mean(ts <= 0.0, axis=1)
        above = np.mean(ts >= 0.0, axis=1)
        asl = np.minimum(1.0, 2.0 * np.minimum(below, above))
        return Significance(
            order=zval,
            significant=significant,
            statistic=asl,
            statistic_name="asl",
            std_errors=se,
            ci_low=lo,
            ci_high=hi,
            extra={"boot_z": zval, "asl": asl, "boot_mean": ts.mean(axis=1)},
        )

    def info(self) -> dict:
        return {
            "n_bootstrap": self.n_bootstrap,
            "interval": self.interval,
            "quantile_method": self.quantile_method,
            "residual_scale": self.residual_scale,
            "noise_regressors": "fixed",
            "bootstrap_evaluations": self.n_evaluations,
            "seed_entropy": str(self.seed_sequence.entropy),
        }


def bootstrap_replicates(fitter: SubsetFitter, fit: SubsetFit, residuals: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Θ* for explicit resampled-residual indices ``idx`` (N × B) — the vectorised kernel, for tests.

    Parameters
    ----------
    fitter : SubsetFitter
    fit : SubsetFit
    residuals : ndarray, shape (N,)
        Residuals to resample.
    idx : ndarray of int, shape (N, B)
        ``ε*_b[n] = residuals[idx[n, b]]``.

    Returns
    -------
    ndarray, shape (k, B)
    """
    blocks = iter([(slice(0, idx.shape[0]), residuals[idx])])
    return fit.theta[:, None] + fitter.deviations(fit, fitter.basis_product(fit, blocks))


def _bootstrap_factory(opts: OptionParser, alpha: float, n_bootstrap: int, seed):
    interval = opts.get("interval", "normal", choices=("normal", "percentile"))
    quantile_method = opts.get("quantile_method", "linear", choices=_QUANTILE_METHODS)
    residual_scale = opts.get("residual_scale", "rescaled", choices=("rescaled", "centered", "raw"))
    block_rows = opts.get("block_rows", 0, kind=int)

    def make(fitter: SubsetFitter, m: int, correction: str) -> BootstrapTester:
        level = per_term_level(alpha, correction, m)
        return BootstrapTester(
            fitter,
            n_bootstrap,
            seed,
            level,
            alpha,
            interval=interval,
            quantile_method=quantile_method,
            residual_scale=residual_scale,
            block_rows=block_rows,
        )

    return make


@register_method("bootstrap")
def bootstrap_method(design: Design, *, alpha: float, n_bootstrap: int, seed, forced, **options) -> SelectionResult:
    """Bootstrap backward elimination (see the module docstring for the options)."""
    opts = OptionParser("bootstrap", options)
    make = _bootstrap_factory(opts, alpha, n_bootstrap, seed)
    return run_backward("bootstrap", design, opts, make, alpha=alpha, forced=forced, seed=seed)
