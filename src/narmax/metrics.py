"""Percent-fit metrics and residual validity tests.

``vaf``       = 100·(1 − var(z − ẑ)/var(z)), variance accounted for (the paper's percent fit).
``nrmse_fit`` = 100·(1 − ‖z − ẑ‖/‖z − mean(z)‖), MATLAB ``compare``'s fit.

Both ignore samples where the prediction is NaN (the warm-up before the largest lag).

Whether a free run is *bounded* is decided here too (:func:`free_run_band`, :class:`Stability`): it
stays within :data:`BAND_FACTOR` output ranges of the measured output's range.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

__all__ = [
    "vaf",
    "nrmse_fit",
    "fit_report",
    "FIT_KEYS",
    "BAND_FACTOR",
    "free_run_band",
    "leaves_band",
    "Stability",
    "CorrelationTest",
    "correlation_tests",
    "cross_correlation",
]

FIT_KEYS = ("one_step_vaf", "free_run_vaf", "one_step_nrmse_fit", "free_run_nrmse_fit")
"""The four labelled percent-fit figures of contract §4 (a metric dict may carry more keys)."""

BAND_FACTOR = 10.0
"""A free run is bounded while it stays within this many measured output ranges of the measured range:
|ŷ − c| ≤ (BAND_FACTOR + ½)·(max z − min z), c the mid-range.  Far wider than any usable model's
overshoot; a diverging free run leaves it within a few samples of starting to grow."""


def _valid(z: np.ndarray, zhat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    z = np.asarray(z, dtype=float)
    zhat = np.asarray(zhat, dtype=float)
    if z.shape != zhat.shape:
        raise ValueError(f"measured and predicted outputs differ in shape: {z.shape} vs {zhat.shape}")
    ok = ~np.isnan(zhat)
    return z[ok], zhat[ok]


def vaf(z: np.ndarray, zhat: np.ndarray) -> float:
    """Variance accounted for, in percent: 100·(1 − var(z − ẑ)/var(z)).  −inf for a diverged prediction.

    Parameters
    ----------
    z : ndarray
        Measured output.
    zhat : ndarray
        Predicted output (NaN samples are ignored).
    """
    z, zhat = _valid(z, zhat)
    if not np.all(np.isfinite(zhat)):
        return float("-inf")
    return float(100.0 * (1.0 - np.var(z - zhat) / np.var(z)))


def nrmse_fit(z: np.ndarray, zhat: np.ndarray) -> float:
    """NRMSE fit in percent (MATLAB ``compare``): 100·(1 − ‖z − ẑ‖/‖z − mean(z)‖).

    Parameters
    ----------
    z : ndarray
        Measured output.
    zhat : ndarray
        Predicted output (NaN samples are ignored).
    """
    z, zhat = _valid(z, zhat)
    if not np.all(np.isfinite(zhat)):
        return float("-inf")
    return float(100.0 * (1.0 - np.linalg.norm(z - zhat) / np.linalg.norm(z - z.mean())))


def fit_report(z: np.ndarray, one_step: np.ndarray, free_run: np.ndarray) -> dict[str, float]:
    """The labelled percent-fit figures of contract §4."""
    return {
        "one_step_vaf": vaf(z, one_step),
        "free_run_vaf": vaf(z, free_run),
        "one_step_nrmse_fit": nrmse_fit(z, one_step),
        "free_run_nrmse_fit": nrmse_fit(z, free_run),
    }


def free_run_band(outputs) -> tuple[float, float]:
    """Centre and half-width of the band a bounded free run stays in (see :data:`BAND_FACTOR`).

    Parameters
    ----------
    outputs : ndarray or sequence of ndarray
        The measured output(s) (several records: their common range).

    Returns
    -------
    centre, bound : float
        Mid-range c of the measured output and the half-width (BAND_FACTOR + ½)·range.
    """
    parts = [np.asarray(outputs, dtype=float)] if isinstance(outputs, np.ndarray) else [
        np.asarray(o, dtype=float) for o in outputs]
    hi = max(float(np.max(p)) for p in parts)
    lo = min(float(np.min(p)) for p in parts)
    width = hi - lo
    if not width > 0:
        width = max(abs(hi), 1.0)
    return 0.5 * (hi + lo), (BAND_FACTOR + 0.5) * width


def leaves_band(y: np.ndarray, band: tuple[float, float]) -> int | None:
    """Index of the first sample of ``y`` outside the band (or not finite); None when it stays inside.

    Parameters
    ----------
    y : ndarray
        Simulated outputs.
    band : (centre, bound)
        From :func:`free_run_band`.
    """
    centre, bound = band
    with np.errstate(invalid="ignore"):
        bad = ~(np.abs(np.asarray(y, dtype=float) - centre) <= bound)
    if not bad.any():
        return None
    return int(np.argmax(bad))


@dataclass
class Stability:
    """Whether a model's free run stays bounded on some inputs (:meth:`narmax.NarmaxModel.stability`).

    Attributes
    ----------
    bounded : bool
        The free run stays within the band on every record.
    peak : float
        Largest |ŷ − centre| over the simulated samples (inf when the free run is not finite).
    bound : float
        Half-width of the band: (BAND_FACTOR + ½) times the measured output range.
    centre : float
        Mid-range of the measured output.
    record, sample : int or None
        Where the free run first leaves the band (None when bounded).
    """

    bounded: bool
    peak: float
    bound: float
    centre: float
    record: int | None = None
    sample: int | None = None

    @classmethod
    def of(cls, simulated, measured, starts) -> Stability:
        """The stability of free runs ``simulated`` against the measured outputs ``measured``.

        Parameters
        ----------
        simulated, measured : sequence of ndarray
            Free run and measured output of every record.
        starts : sequence of int
            First simulated sample of every record (samples before it are not judged).
        """
        band = free_run_band(list(measured))
        centre, bound = band
        peak = 0.0
        where = None
        for i, (y, s) in enumerate(zip(simulated, starts, strict=True)):
            part = np.asarray(y, dtype=float)[s:]
            if part.size == 0:
                continue
            with np.errstate(invalid="ignore"):
                dev = np.abs(part - centre)
            peak = float("inf") if not np.all(np.isfinite(dev)) else max(peak, float(np.max(dev)))
            n = leaves_band(part, band)
            if n is not None and where is None:
                where = (i, s + n)
        return cls(where is None, peak, bound, centre, None if where is None else where[0],
                   None if where is None else where[1])

    def to_dict(self) -> dict[str, object]:
        """JSON form: ``bounded``, ``peak`` (None when infinite), ``bound``, ``centre``, ``record``, ``sample``."""
        return {
            "bounded": bool(self.bounded),
            "peak": float(self.peak) if np.isfinite(self.peak) else None,
            "bound": float(self.bound),
            "centre": float(self.centre),
            "record": self.record,
            "sample": self.sample,
        }

    def message(self) -> str:
        """One line for a warning (empty when bounded)."""
        if self.bounded:
            return ""
        return (f"the model's free run on the identification input is unbounded: it leaves the band "
                f"{self.centre:.4g} ± {self.bound:.4g} at sample {self.sample} of record {self.record}")


def cross_correlation(a: np.ndarray, b: np.ndarray, max_lag: int) -> tuple[np.ndarray, np.ndarray]:
    """Normalised cross-correlation φ_ab(τ) for τ = −max_lag…max_lag (a, b mean-removed inside).

    Returns
    -------
    lags, phi : ndarray
    """
    a = np.asarray(a, float) - np.mean(a)
    b = np.asarray(b, float) - np.mean(b)
    n = a.size
    denom = np.sqrt((a @ a) * (b @ b))
    lags = np.arange(-max_lag, max_lag + 1)
    phi = np.empty(lags.size)
    for i, k in enumerate(lags):
        phi[i] = (a[max(0, -k) : n - max(0, k)] @ b[max(0, k) : n - max(0, -k)]) / denom if denom > 0 else 0.0
    return lags, phi


@dataclass
class CorrelationTest:
    """One residual correlation test: φ(τ) with its 95 % band ±1.96/√N."""

    name: str
    lags: np.ndarray
    values: np.ndarray
    band: float
    ignore_zero_lag: bool = False

    @property
    def fraction_outside(self) -> float:
        """Fraction of lags whose correlation lies outside the band (≈ 5 % for a valid model)."""
        mask = np.ones(self.lags.size, bool)
        if self.ignore_zero_lag:
            mask &= self.lags != 0
        return float(np.mean(np.abs(self.values[mask]) > self.band))

    @property
    def passed(self) -> bool:
        """Heuristic pass: at most 10 % of the lags outside the band."""
        return self.fraction_outside <= 0.10


def correlation_tests(
    residuals: np.ndarray, u: np.ndarray, max_lag: int = 20, confidence: float = 0.95
) -> list[CorrelationTest]:
    """Billings' model validity tests on prediction errors ε and input u.

    φ_εε(τ) = δ(τ), φ_uε(τ) = 0, φ_u²'ε(τ) = 0, φ_u²'ε²(τ) = 0 and φ_ε(εu)(τ) = 0 (τ ≥ 0) for a
    valid model, where u²' = u² − mean(u²).  The band is ±z(1 − (1 − confidence)/2)/√N.

    Parameters
    ----------
    residuals : ndarray
        One-step prediction errors ε (non-finite samples are dropped).
    u : ndarray
        Input (the first column is used for several inputs).
    max_lag : int, default 20
        Largest lag τ.
    confidence : float, default 0.95
        Level of the band.

    Returns
    -------
    list of CorrelationTest
    """
    eps = np.asarray(residuals, float)
    ok = np.isfinite(eps)
    eps = eps[ok]
    u = np.asarray(u, float)
    u = (u if u.ndim == 1 else u[:, 0])[ok]
    n = eps.size
    band = float(stats.norm.ppf(0.5 + confidence / 2) / np.sqrt(n))
    u2 = u**2 - np.mean(u**2)
    e0 = eps - eps.mean()
    tests = []
    lags, v = cross_correlation(eps, eps, max_lag)
    tests.append(CorrelationTest("phi_ee", lags, v, band, ignore_zero_lag=True))
    lags, v = cross_correlation(u, eps, max_lag)
    tests.append(CorrelationTest("phi_ue", lags, v, band))
    lags, v = cross_correlation(u2, eps, max_lag)
    tests.append(CorrelationTest("phi_u2e", lags, v, band))
    lags, v = cross_correlation(u2, eps**2 - np.mean(eps**2), max_lag)
    tests.append(CorrelationTest("phi_u2e2", lags, v, band))
    # φ_ε(εu)(τ) = E[ε(n) ε(n−1−τ) u(n−1−τ)], τ ≥ 0
    eu = np.zeros(n)
    eu[1:] = (e0 * u)[:-1]
    lags, v = cross_correlation(eu, eps, max_lag)
    keep = lags >= 0
    tests.append(CorrelationTest("phi_e_eu", lags[keep], v[keep], band))
    return tests
