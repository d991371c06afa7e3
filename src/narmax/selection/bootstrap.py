"""Bootstrap structure detection with backward elimination (paper Sec. IV.C, Eqs. 14–15), and ``frols+bootstrap``.

Each elimination step estimates the current model, giving Ψ, θ̂ and the residuals ε̂.
B bootstrap data sets Z* = Ψθ̂ + ε* (Eq. 14) are formed by resampling ε̂ with replacement, and
re-estimated: with Ψ = QR,

    θ*_b = θ̂ + R⁻¹Qᵀε*_b,     all b at once:  Θ* = θ̂ 1ᵀ + R⁻¹ (Qᵀ E*),  E* = [ε*_1 … ε*_B],

one ``(p × N)(N × B)`` product and one small solve from the factorisation the fit already has (no
loop of least-squares solves; the kernel is :mod:`narmax.estimation.bootstrap_kernel`).  ``Qᵀ E*`` is
accumulated over row blocks so ``E*`` is never stored whole.  The replicates give percentile
intervals (Eq. 15) and bootstrap standard errors; backward elimination proceeds as in
:mod:`narmax.selection.elimination`.  ``frols+bootstrap`` starts it from a FROLS pre-selection.

Decisions (measured; see ``docs/selection.md``)
-----------------------------------------------
* Noise regressors are re-estimated to first order within the replicates
  (``noise_regressors="linearized"``): θ* − θ̂ = M⁻¹Qᵀε* with M = QᵀΨ̃
  (:mod:`narmax.estimation.sandwich`) — calibrated like a full model-based refit at the cost of one
  filter pass.  ``"fixed"`` holds the e-columns of the final ELS iteration fixed (a noisy copy of the
  Eq. 10 t test); ``"refit"`` re-simulates and re-runs ELS per replicate (B full fits).
  A prediction-error fit's replicates are always the linearised re-estimates (Ψ̃ᵀΨ̃)⁻¹Ψ̃ᵀε*.
* One resampling pattern (the index matrix) is drawn once per detection from the seed and reused
  at every elimination step (common random numbers): step-to-step differences then reflect the
  model change, not fresh Monte-Carlo noise.
* Residuals are centred and rescaled by √(N/(N − p)) before resampling (``residual_scale=
  "rescaled"``), so the bootstrap variance matches σ̂² = RSS/(N − p) instead of RSS/N.
* ``interval="normal"`` (default): the decision at the per-term level uses the bootstrap
  standard error, θ̂ ± t(1 − a/2; ν)·sd*(θ*) with ν = 1/(1/(B−1) + 1/(N−k)) for the Monte-Carlo
  error of sd* (see :meth:`BootstrapTester.critical_value`); ``interval="percentile"`` uses the
  percentile interval at that level, which needs B ≥ 2/a replicates (with the Bonferroni level
  a = alpha/m that is thousands).  The *reported* intervals are always the percentile intervals at
  level alpha.
* Percentiles use ``np.quantile(..., method=quantile_method)``, default ``"weibull"`` (the
  (B+1)p-th order statistic).

Options
-------
noise_regressors : {"linearized", "fixed", "refit"}, default "linearized"
interval : {"normal", "percentile"}, default "normal"
quantile_method : str, default "weibull"
    Any ``numpy.quantile`` method.
residual_scale : {"rescaled", "centered", "raw"}, default "rescaled"
block_rows : int, default 0 (automatic)
    Rows per block of the replicate product.
correction, removal, reentry, preselect, min_rows_per_term, preselect_criterion, step_tol
    As for the t test (:mod:`narmax.selection.ttest`; ``removal`` defaults to ``"joint"``: the joint test
    uses the covariance of the B replicates, Hotelling's T² against F(q, B − q), for sets of up to B/2 terms,
    the estimator's covariance against F(q, N − k) for larger ones).
max_iter, tol, residuals, estimator
    Estimation options.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

from ..data import Record
from ..errors import NarmaxError, ParameterError
from ..estimation import SubModelFit, SubsetFitter
from ..estimation.statistics import t_critical
from ..parallel import as_seed_sequence, worker_count
from ..recursion import _compile_feedback, _recurse
from ..regressors import Design, _term_column, record_signals
from ..terms import Term
from .elimination import Significance, run_backward
from .options import OptionParser, per_term_level
from .registry import register_method
from .results import SelectionResult

__all__ = [
    "BootstrapTester",
    "as_seed_sequence",
    "min_replicates",
    "bootstrap_replicates",
    "bootstrap_method",
    "frols_bootstrap_method",
]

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


REPLICATE_BLOCK = 25
"""Replicates per block of the bootstrap product (the unit of work of one thread)."""


def min_replicates(level: float) -> int:
    """Smallest B for which a two-sided percentile interval at ``level`` exists: B·level/2 ≥ 1."""
    return int(math.ceil(2.0 / level - 1e-9))


class BootstrapTester:
    """Residual-bootstrap tester of the elimination driver (all B replicates in one product).

    Parameters
    ----------
    fitter : SubsetFitter
        The fitter of the design.
    n_bootstrap : int
        Replicates B.
    seed : int, SeedSequence or None
        Seed of the resampling indices.
    level : float
        Per-term level of the decision.
    alpha : float
        Level of the reported percentile intervals.
    interval : {"normal", "percentile"}, default "normal"
        Decision by bootstrap standard error or by percentile interval.
    quantile_method : str, default "weibull"
        ``numpy.quantile`` method of the percentiles.
    residual_scale : {"rescaled", "centered", "raw"}, default "rescaled"
        What is resampled.
    block_rows : int, default 0
        Rows per block (0 = automatic).
    noise_regressors : {"linearized", "fixed", "refit"}, default "linearized"
        How the replicates treat the noise regressors.
    els_options : dict, optional
        ``max_iter`` / ``tol`` of the ``refit`` replicates.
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
        quantile_method: str = "weibull",
        residual_scale: str = "rescaled",
        block_rows: int = 0,
        noise_regressors: str = "linearized",
        els_options: dict | None = None,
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
        self.noise_regressors = noise_regressors
        self.els_options = dict(els_options or {})
        self.seed_sequence = as_seed_sequence(seed)
        n = fitter.n
        rng = np.random.default_rng(self.seed_sequence)
        dtype = np.int32 if n < 2**31 else np.int64
        self.idx = rng.integers(0, n, size=(n, b), dtype=dtype)
        # fixed column blocks of replicates: threads split the product by block, and the result
        # does not depend on the number of threads
        width = REPLICATE_BLOCK
        self.idx_blocks = [
            (b0, min(b0 + width, b), np.ascontiguousarray(self.idx[:, b0 : min(b0 + width, b)]))
            for b0 in range(0, b, width)
        ]
        self.block_rows = int(block_rows) if block_rows else max(256, (1 << 19) // max(width, 1))
        self.workers = worker_count()
        self.n_evaluations = 0

    def critical_value(self, dof: int) -> float:
        """Critical |θ̂|/sd* of the ``normal`` decision at the per-term level.

        sd* is estimated from B replicates, and the replicates resample residuals with N − k
        degrees of freedom, so θ̂/sd* is referred to Student's t with
        ν = 1 / (1/(B − 1) + 1/(N − k)) degrees of freedom (Welch–Satterthwaite): with B = 100
        and a Bonferroni level, the plain normal quantile would let the Monte-Carlo error of sd*
        inflate the false-inclusion rate by up to 2× (measured).
        """
        return t_critical(self.level, self._nu(dof))

    def _nu(self, dof: int) -> float:
        return 1.0 / (1.0 / max(self.n_bootstrap - 1, 1) + 1.0 / max(dof, 1))

    def resampling_residuals(self, fit: SubModelFit) -> np.ndarray:
        """Residuals to resample: the fit's resampling population, centred and rescaled as configured.

        That is the least-squares residuals of an ELS fit, the prediction errors on the criterion's
        rows of a prediction-error fit (``resampling_population()``).
        """
        e = fit.resampling_population()
        if self.residual_scale == "raw":
            return e
        e = e - e.mean()
        if self.residual_scale == "rescaled":
            n = e.shape[0]
            e = e * math.sqrt(n / max(n - fit.k, 1))
        return e

    def replicates(self, fit: SubModelFit, precise: bool = True) -> np.ndarray:
        """Bootstrap estimates Θ* (k × B) of the sub-model ``fit``.

        ``precise=False`` (screening a loosely converged fit) uses fixed noise regressors even
        when ``noise_regressors="linearized"``.
        """
        self.n_evaluations += 1
        if fit.k == 0:
            return np.zeros((0, self.n_bootstrap))
        e = self.resampling_residuals(fit)
        if self.noise_regressors == "refit":
            return self._refit_replicates(fit, e)
        dev = fit.replicate_deviations(
            self.fitter, e, self.idx_blocks, self.block_rows, self.workers,
            linearized=self.noise_regressors == "linearized" and precise,
        )
        return fit.theta[:, None] + dev

    def __call__(self, fit: SubModelFit, precise: bool = True) -> Significance:
        ts = self.replicates(fit, precise)
        k = fit.k
        if k == 0:
            z = np.zeros(0)
            return Significance(z, np.zeros(0, bool), z, "asl", z, z, z, z, {"boot_z": z, "asl": z})
        se = ts.std(axis=1, ddof=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            zval = np.where(se > 0, np.abs(fit.theta) / se, np.inf)
        qm = self.quantile_method
        a = self.alpha
        lo, hi = np.quantile(ts, [a / 2.0, 1.0 - a / 2.0], axis=1, method=qm)
        if self.interval == "percentile":
            dlo, dhi = np.quantile(ts, [self.level / 2.0, 1.0 - self.level / 2.0], axis=1, method=qm)
            significant = (dlo > 0) | (dhi < 0)
            with np.errstate(divide="ignore", invalid="ignore"):
                gap = np.where(significant, np.maximum(dlo, -dhi), np.minimum(-dlo, dhi)) / se
            distance = np.where(significant, 1.0, -1.0) * np.abs(np.nan_to_num(gap, posinf=1e9))
        else:
            crit = self.critical_value(fit.dof)
            significant = zval > crit
            distance = zval - crit
        below = np.mean(ts <= 0.0, axis=1)
        above = np.mean(ts >= 0.0, axis=1)
        asl = np.minimum(1.0, 2.0 * np.minimum(below, above))
        # p value of the decision (for step-down levels): t(ν) tail of θ̂/sd*, the ASL for percentile decisions
        p_value = asl if self.interval == "percentile" else 2.0 * stats.t.sf(zval, self._nu(fit.dof))
        return Significance(
            order=zval,
            significant=significant,
            statistic=asl,
            statistic_name="asl",
            std_errors=se,
            ci_low=lo,
            ci_high=hi,
            distance=distance,
            extra={"boot_z": zval, "asl": asl, "boot_mean": ts.mean(axis=1), "p_value": p_value},
            interval="bootstrap_percentile",
            replicates=ts,
            covariance=np.atleast_2d(np.cov(ts)),
            joint_dof=float(self.n_bootstrap),
            joint_kind="bootstrap_hotelling",
            fallback=lambda: self._analytic_covariance(fit, precise),
        )

    def _analytic_covariance(self, fit: SubModelFit, precise: bool) -> tuple[np.ndarray, float]:
        """The estimator's covariance of ``fit`` (linearised ELS / prediction error) and its dof."""
        if precise and self.noise_regressors == "linearized":
            return fit.asymptotic_unscaled_covariance(self.fitter) * fit.sigma2, float(fit.dof)
        return fit.unscaled_covariance() * fit.sigma2, float(fit.dof)

    def _refit_replicates(self, fit: SubModelFit, e: np.ndarray) -> np.ndarray:
        """Model-based replicates: simulate the fitted model driven by resampled residuals, re-run ELS.

        Every replicate has its own output (hence its own z- and e-regressors), so nothing is
        shared and each replicate costs a full ELS fit — B times the work of ``"fixed"``.
        """
        design = self.fitter.design
        terms = [design.terms[c] for c in fit.cols]
        out = np.empty((fit.k, self.n_bootstrap))
        opts = {
            "max_iter": self.els_options.get("max_iter", 50),
            "tol": self.els_options.get("tol", 1e-6),
            "warn": False,
        }
        for b in range(self.n_bootstrap):
            innov = e[self.idx[:, b]]
            records = []
            for r, lo, hi in zip(design.records, design.offsets[:-1], design.offsets[1:], strict=True):
                z_star = _simulate_with_innovations(terms, fit.theta, r, design.max_lag, innov[lo:hi])
                records.append(Record(r.u, z_star, r.fs, r.input_columns, r.output_column))
            d_b = Design(terms, records, max_lag=design.max_lag)
            f_b = SubsetFitter(d_b, self.fitter.residual_mode)
            try:
                out[:, b] = f_b.els(np.arange(len(terms)), **opts).theta
            except NarmaxError:
                out[:, b] = np.nan
        return out

    def info(self) -> dict:
        """Method-specific entries of the result's info."""
        return {
            "n_bootstrap": self.n_bootstrap,
            "interval": self.interval,
            "quantile_method": self.quantile_method,
            "residual_scale": self.residual_scale,
            "noise_regressors": self.noise_regressors,
            "bootstrap_evaluations": self.n_evaluations,
            "seed_entropy": str(self.seed_sequence.entropy),
        }


def bootstrap_replicates(
    fitter: SubsetFitter, fit: SubModelFit, residuals: np.ndarray, idx: np.ndarray
) -> np.ndarray:
    """Θ* for explicit resampled-residual indices ``idx`` (N × B) — the vectorised kernel, for tests.

    Parameters
    ----------
    fitter : SubsetFitter
        The fitter of the design.
    fit : SubsetFit or PemFit
        The sub-model.
    residuals : ndarray, shape (N,)
        Residuals to resample.
    idx : ndarray of int, shape (N, B)
        ``ε*_b[n] = residuals[idx[n, b]]``.

    Returns
    -------
    ndarray, shape (k, B)
    """
    return fit.theta[:, None] + fit.replicate_deviations(fitter, residuals, idx)


def _simulate_with_innovations(terms, theta, record: Record, start: int, innov: np.ndarray) -> np.ndarray:
    """Output of the model ``Σθψ + e`` driven by the innovations ``innov`` (rows ``start…``).

    Samples before ``start`` are the measured outputs (initial conditions); e is zero there.
    """

    n = record.n_samples
    e_full = np.zeros(n)
    e_full[start:] = innov
    known = record_signals(record, e_full)
    rows = n - start
    x = np.array(innov, dtype=float, copy=True)
    cache: dict = {}
    fb_static, fb_atoms, fb_theta = [], [], []
    for term, th in zip(terms, theta, strict=True):
        if not term.involves("z"):
            x += th * _term_column(term, known, start, n, cache)
            continue
        fb_static.append(Term([(a, p) for a, p in term.factors if "z" not in a.signals]))
        fb_atoms.append([(a, p) for a, p in term.factors if "z" in a.signals])
        fb_theta.append(th)
    mult = np.empty((rows, len(fb_static)))
    for j, (t, th) in enumerate(zip(fb_static, fb_theta, strict=True)):
        mult[:, j] = th * _term_column(t, known, start, n, cache)
    encoded = _compile_feedback(fb_atoms)
    if encoded is None:
        raise ParameterError("noise_regressors='refit' needs terms whose z-factors use built-in bases")
    buf = np.array(record.z, dtype=float)
    buf[start:] = 0.0
    with np.errstate(over="ignore", invalid="ignore"):
        _recurse(x, mult, *encoded, buf, buf, start, 1)
    return buf


def _bootstrap_factory(opts: OptionParser, alpha: float, n_bootstrap: int, seed):
    interval = opts.get("interval", "normal", choices=("normal", "percentile"))
    quantile_method = opts.get("quantile_method", "weibull", choices=_QUANTILE_METHODS)
    residual_scale = opts.get("residual_scale", "rescaled", choices=("rescaled", "centered", "raw"))
    block_rows = opts.get("block_rows", 0, kind=int)
    noise_regressors = opts.get("noise_regressors", "linearized", choices=("linearized", "fixed", "refit"))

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
            noise_regressors=noise_regressors,
        )

    return make


@register_method("bootstrap")
def bootstrap_method(
    design: Design, *, alpha: float, n_bootstrap: int, seed, forced, cache=None, **options
) -> SelectionResult:
    """Bootstrap backward elimination (see the module docstring for the options)."""
    opts = OptionParser("bootstrap", options)
    make = _bootstrap_factory(opts, alpha, n_bootstrap, seed)
    return run_backward("bootstrap", design, opts, make, alpha=alpha, forced=forced, seed=seed, cache=cache)


@register_method("frols+bootstrap")
def frols_bootstrap_method(
    design: Design, *, alpha: float, n_bootstrap: int, seed, forced, cache=None, **options
) -> SelectionResult:
    """FROLS pre-selection, then bootstrap backward elimination (options of ``bootstrap``)."""
    opts = OptionParser("frols+bootstrap", options)
    make = _bootstrap_factory(opts, alpha, n_bootstrap, seed)
    return run_backward(
        "frols+bootstrap", design, opts, make, alpha=alpha, forced=forced, seed=seed, cache=cache,
        preselect_default="always",
    )
