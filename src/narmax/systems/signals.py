"""Excitation signals and measurement noise for simulated identification experiments.

Every function takes an explicit random source (``rng``): a :class:`numpy.random.Generator`, a
:class:`numpy.random.SeedSequence` or an integer seed.  Integers are turned into generators with
``np.random.default_rng(np.random.SeedSequence(seed))``, so the same seed always gives the same
signal, and the global NumPy random state is never used.

* :func:`uniform_white` — the paper's simulation input (Sec. VI): uniform, white, zero mean,
  variance 8 rad² (uniform on ±√24 ≈ ±4.9 rad).
* :func:`multisine` — the flight-test input (Sec. VII): a multisine in 3–35 Hz lasting 26 s,
  generated at 400 Hz and decimated by 2 to 200 Hz.
* :func:`add_noise_snr` — Gaussian white output noise at an exactly realised signal-to-noise ratio.
* :func:`check_snr` and :func:`fresh_seed_sequence` — the SNR and seed arguments every simulator
  (:mod:`narmax.systems.aeroelastic`, :mod:`narmax.systems.benchmarks`) validates the same way.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import scipy.signal

from ..errors import DataError, ParameterError

__all__ = [
    "RandomSource",
    "as_generator",
    "fresh_seed_sequence",
    "check_snr",
    "uniform_white",
    "multisine",
    "MultisineSignal",
    "crest_factor",
    "add_noise_snr",
    "realised_snr_db",
]

RandomSource = np.random.Generator | np.random.SeedSequence | int
"""Accepted random sources: a generator, a seed sequence or a non-negative integer seed."""


def as_generator(rng: RandomSource | None, *, what: str = "this function") -> np.random.Generator:
    """Turn a random source into a :class:`numpy.random.Generator`.

    Parameters
    ----------
    rng : Generator, SeedSequence or int
        A generator is returned unchanged (and advanced by the caller's draws); a seed sequence or
        an integer seed gives ``np.random.default_rng(np.random.SeedSequence(seed))``.
    what : str, optional
        Name of the caller, used in the error message.

    Returns
    -------
    numpy.random.Generator
        The generator to draw from.

    Raises
    ------
    ParameterError
        If ``rng`` is ``None`` (an explicit source is required for reproducibility), a negative
        integer, or of another type.
    """
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, np.random.SeedSequence):
        return np.random.default_rng(rng)
    if rng is None:
        raise ParameterError(f"{what} needs an explicit rng (numpy Generator, SeedSequence or integer seed)")
    if isinstance(rng, bool) or not isinstance(rng, int | np.integer):
        raise ParameterError(
            f"rng of {what} must be a numpy Generator, SeedSequence or integer seed, got {type(rng).__name__}"
        )
    if rng < 0:
        raise ParameterError(f"seed of {what} must be a non-negative integer, got {rng}")
    return np.random.default_rng(np.random.SeedSequence(int(rng)))


def fresh_seed_sequence(seed: int | np.random.SeedSequence) -> np.random.SeedSequence:
    """The seed of one simulated realization, as a new :class:`numpy.random.SeedSequence`.

    Simulators spawn their input and noise streams from the returned sequence.  A SeedSequence
    argument is copied (same entropy, spawn key and pool size), so the streams do not depend on
    children the caller may already have spawned from it.

    Parameters
    ----------
    seed : int or numpy.random.SeedSequence
        A non-negative integer (``SeedSequence(seed)``) or a seed sequence.

    Returns
    -------
    numpy.random.SeedSequence
        A sequence nobody has spawned from.

    Raises
    ------
    ParameterError
        For ``None``, booleans, negative or non-integer numbers and other types (a realization
        needs an explicit seed to be reproducible).
    """
    if isinstance(seed, np.random.SeedSequence):
        return np.random.SeedSequence(seed.entropy, spawn_key=seed.spawn_key, pool_size=seed.pool_size)
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ParameterError(f"seed must be a non-negative integer or a SeedSequence, got {seed!r}")
    return np.random.SeedSequence(int(seed))


def check_snr(snr_db: object, *, allow_none: bool = True) -> float | None:
    """Validate a signal-to-noise ratio in dB.

    Parameters
    ----------
    snr_db : float or None
        The SNR; ``None`` means noise-free data where ``allow_none`` is true.
    allow_none : bool, default True
        Accept ``None``.

    Returns
    -------
    float or None
        The SNR as a float (``None`` passed through).

    Raises
    ------
    ParameterError
        If ``snr_db`` is not a number, is not finite, or is ``None`` while ``allow_none`` is false.
    """
    hint = "use snr_db=None for noise-free data" if allow_none else "omit the noise for a noise-free signal"
    if snr_db is None:
        if allow_none:
            return None
        raise ParameterError(f"snr_db must be a finite number of dB, got None ({hint})")
    try:
        snr = float(snr_db)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        what = "a finite number of dB or None" if allow_none else "a finite number of dB"
        raise ParameterError(f"snr_db must be {what}, got {snr_db!r}") from None
    if not np.isfinite(snr):
        raise ParameterError(f"snr_db must be finite, got {snr_db!r} ({hint})")
    return snr


def _check_count(n: object, name: str = "n", minimum: int = 1) -> int:
    if isinstance(n, bool) or not isinstance(n, int | np.integer):
        raise ParameterError(f"{name} must be an integer, got {n!r}")
    if n < minimum:
        raise DataError(f"{name} must be at least {minimum}, got {n}")
    return int(n)


def _check_positive(value: object, name: str) -> float:
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a positive number, got {value!r}") from None
    if not (np.isfinite(v) and v > 0):
        raise ParameterError(f"{name} must be positive and finite, got {value!r}")
    return v


def uniform_white(n: int, variance: float = 8.0, *, rng: RandomSource) -> np.ndarray:
    """Zero-mean uniform white noise of a given variance.

    The samples are independent and uniform on ``[-sqrt(3*variance), +sqrt(3*variance)]``; the
    default ``variance=8`` is the paper's input (Sec. VI: variance 8 rad², amplitude ±√24 ≈ ±4.9 rad).

    Parameters
    ----------
    n : int
        Number of samples (≥ 1).
    variance : float, default 8.0
        Variance of the distribution (not of the realised sample), in the squared input unit.
    rng : Generator, SeedSequence or int
        Random source (required).

    Returns
    -------
    ndarray, shape (n,)
        The samples.

    Raises
    ------
    ParameterError
        If ``variance`` is not positive and finite or ``rng`` is missing.
    DataError
        If ``n < 1``.
    """
    n = _check_count(n)
    variance = _check_positive(variance, "variance")
    gen = as_generator(rng, what="uniform_white")
    half_width = float(np.sqrt(3.0 * variance))
    return gen.uniform(-half_width, half_width, size=n)


def crest_factor(x: np.ndarray) -> float:
    """Crest factor ``max|x| / rms(x)`` of a signal (rms about zero).

    Parameters
    ----------
    x : array_like
        Signal samples.

    Returns
    -------
    float
        The crest factor (√2 for a sine, √3 for a triangle or uniform ramp).

    Raises
    ------
    DataError
        If the signal is empty, non-finite or identically zero.
    """
    x = np.asarray(x, dtype=float)
    if x.size == 0 or not np.all(np.isfinite(x)):
        raise DataError("crest factor needs a non-empty, finite signal")
    rms = float(np.sqrt(np.mean(x**2)))
    if rms == 0.0:
        raise DataError("crest factor of an all-zero signal is undefined")
    return float(np.max(np.abs(x)) / rms)


@dataclass(frozen=True)
class MultisineSignal:
    """A multisine excitation (result of :func:`multisine`).

    Unpacks as ``signal, crest_factor = multisine(...)``.

    Attributes
    ----------
    signal : ndarray, shape (N,)
        The decimated multisine, scaled to the requested peak amplitude.
    crest_factor : float
        ``max|signal| / rms(signal)`` of the returned (decimated) signal.
    fs : float
        Sampling rate of ``signal`` in Hz (``fs_gen / decimate``).
    frequencies : ndarray
        Frequencies of the sine components in Hz (multiples of ``1/duration``).
    phases : ndarray
        Phases of the components in rad.
    fs_gen : float
        Sampling rate at which the multisine was generated, Hz.
    """

    signal: np.ndarray
    crest_factor: float
    fs: float
    frequencies: np.ndarray
    phases: np.ndarray
    fs_gen: float

    def __iter__(self) -> Iterator[object]:
        """Iterate over ``(signal, crest_factor)`` so the result unpacks as a pair."""
        return iter((self.signal, self.crest_factor))


def multisine(
    fs_gen: float = 400.0,
    f_lo: float = 3.0,
    f_hi: float = 35.0,
    duration: float = 26.0,
    decimate: int = 2,
    *,
    amplitude: float = 1.0,
    phases: str = "random",
    rng: RandomSource | None = None,
) -> MultisineSignal:
    """Band-limited multisine, generated at ``fs_gen`` and decimated (paper Sec. VII).

    The signal is a sum of equal-amplitude cosines at every multiple of the frequency resolution
    ``1/duration`` inside ``[f_lo, f_hi]`` (so one record is exactly one period at ``fs_gen``):

        x(t) = Σ_k cos(2π f_k t + φ_k),

    generated on ``round(duration * fs_gen)`` samples, decimated by ``decimate`` with
    :func:`scipy.signal.decimate` (order-8 Chebyshev type I anti-alias filter, zero phase) and
    finally scaled so that ``max|x| = amplitude``.  With the defaults (the AAW flight test: 3–35 Hz,
    26 s, 400 Hz decimated by 2) the result has 5,200 samples at 200 Hz and 833 components.

    Parameters
    ----------
    fs_gen : float, default 400.0
        Generation sampling rate in Hz.
    f_lo, f_hi : float, default 3.0 and 35.0
        Band edges in Hz; ``0 < f_lo <= f_hi < 0.8 * fs_gen / (2 * decimate)`` (the upper edge must
        lie inside the pass band of the decimation filter).
    duration : float, default 26.0
        Length of the record in seconds.
    decimate : int, default 2
        Decimation factor (1 = no decimation).
    amplitude : float, default 1.0
        Peak absolute value of the returned signal.
    phases : {"random", "schroeder"}, default "random"
        ``"random"``: independent phases uniform on [0, 2π) drawn from ``rng``; ``"schroeder"``:
        Schroeder's low-crest-factor phases φ_k = -π k (k-1) / K (deterministic, ``rng`` unused).
    rng : Generator, SeedSequence or int, optional
        Random source; required for random phases.

    Returns
    -------
    MultisineSignal
        The signal with its crest factor, sampling rate, component frequencies and phases; it
        unpacks as ``(signal, crest_factor)``.

    Raises
    ------
    ParameterError
        On non-positive rates or durations, an empty or out-of-range band, an unknown phase rule or
        a missing ``rng`` for random phases.
    """
    fs_gen = _check_positive(fs_gen, "fs_gen")
    duration = _check_positive(duration, "duration")
    amplitude = _check_positive(amplitude, "amplitude")
    f_lo = _check_positive(f_lo, "f_lo")
    f_hi = _check_positive(f_hi, "f_hi")
    if isinstance(decimate, bool) or not isinstance(decimate, int | np.integer) or decimate < 1:
        raise ParameterError(f"decimate must be a positive integer, got {decimate!r}")
    decimate = int(decimate)
    if phases not in ("random", "schroeder"):
        raise ParameterError(f"unknown multisine phase rule {phases!r} (expected 'random' or 'schroeder')")
    fs_out = fs_gen / decimate
    f_max = 0.8 * fs_out / 2.0 if decimate > 1 else fs_gen / 2.0
    if f_lo > f_hi:
        raise ParameterError(f"multisine band is empty: f_lo = {f_lo} Hz > f_hi = {f_hi} Hz")
    if f_hi >= f_max:
        raise ParameterError(
            f"multisine upper edge f_hi = {f_hi} Hz must be below {f_max:g} Hz "
            f"(pass band of the output rate {fs_out:g} Hz)"
        )
    n_gen = int(round(duration * fs_gen))
    df = fs_gen / n_gen
    k = np.arange(int(np.ceil(f_lo / df - 1e-9)), int(np.floor(f_hi / df + 1e-9)) + 1)
    if k.size == 0:
        raise ParameterError(
            f"no multisine component in [{f_lo}, {f_hi}] Hz at resolution {df:g} Hz (duration too short)"
        )
    if phases == "random":
        gen = as_generator(rng, what="multisine with random phases")
        phi = gen.uniform(0.0, 2.0 * np.pi, size=k.size)
    else:
        idx = np.arange(1, k.size + 1)
        phi = np.mod(-np.pi * idx * (idx - 1) / k.size, 2.0 * np.pi)
    spectrum = np.zeros(n_gen // 2 + 1, dtype=complex)
    spectrum[k] = np.exp(1j * phi)
    x = np.fft.irfft(spectrum, n=n_gen) * n_gen / 2.0  # = Σ cos(2π f_k t + φ_k)
    if decimate > 1:
        x = scipy.signal.decimate(x, decimate, zero_phase=True)
    x = x * (amplitude / np.max(np.abs(x)))
    return MultisineSignal(
        signal=x,
        crest_factor=crest_factor(x),
        fs=fs_out,
        frequencies=k * df,
        phases=phi,
        fs_gen=fs_gen,
    )


def realised_snr_db(y: np.ndarray, e: np.ndarray) -> float:
    """Realised signal-to-noise ratio ``10·log10(var(y)/var(e))`` in dB (population variances).

    Parameters
    ----------
    y : array_like
        Noise-free signal.
    e : array_like
        Noise sample.

    Returns
    -------
    float
        The SNR in dB.
    """
    return float(10.0 * np.log10(np.var(np.asarray(y, float)) / np.var(np.asarray(e, float))))


def add_noise_snr(y: np.ndarray, snr_db: float, *, rng: RandomSource) -> tuple[np.ndarray, np.ndarray]:
    """Add Gaussian white noise to a signal at an exactly realised SNR.

    A standard normal sample ``w`` is drawn and scaled so that the realised ratio
    ``10·log10(var(y)/var(e))`` (population variances of the actual samples) equals ``snr_db`` to
    round-off; the noise is not demeaned, so it is still a scaled Gaussian white sequence.

    Parameters
    ----------
    y : array_like, shape (N,)
        Noise-free signal (N ≥ 2, finite, not constant).
    snr_db : float
        Signal-to-noise ratio in dB; must be finite (use the noise-free signal for "no noise").
    rng : Generator, SeedSequence or int
        Random source (required).

    Returns
    -------
    z : ndarray, shape (N,)
        Noisy signal ``y + e``.
    e : ndarray, shape (N,)
        The noise that was added.

    Raises
    ------
    ParameterError
        If ``snr_db`` is not a finite number or ``rng`` is missing.
    DataError
        If ``y`` is not a finite 1-D signal of at least 2 samples with non-zero variance.
    """
    snr = check_snr(snr_db, allow_none=False)
    assert snr is not None  # allow_none=False never returns None
    y = np.asarray(y, dtype=float)
    if y.ndim != 1 or y.size < 2:
        raise DataError(f"add_noise_snr needs a 1-D signal of at least 2 samples, got shape {y.shape}")
    if not np.all(np.isfinite(y)):
        raise DataError("add_noise_snr: the signal contains non-finite values")
    var_y = float(np.var(y))
    if var_y == 0.0:
        raise DataError("add_noise_snr: the signal is constant, so its SNR is undefined")
    gen = as_generator(rng, what="add_noise_snr")
    w = gen.standard_normal(y.size)
    e = w * np.sqrt(var_y / (10.0 ** (snr / 10.0) * float(np.var(w))))
    return y + e, e
