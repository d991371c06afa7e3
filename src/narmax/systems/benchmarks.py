"""Systems with a known NARMAX structure, for structure-detection studies (``narmax montecarlo --system``).

Every system is an object with

* ``name``, ``description``;
* ``default_candidates`` — the candidate-set spec the system is studied with;
* ``default_snr_db`` and ``default_n`` — the grids ``narmax montecarlo`` uses when none is given;
* :meth:`truth` — the true terms (canonical text) and coefficients;
* :meth:`simulate` ``(n, snr_db, seed)`` → :class:`Realization` ``(record, terms, coefficients)``;
* :meth:`to_dict` — a JSON description (it becomes part of a study's configuration, so a store written for
  a system with other parameters is refused).

:func:`get_system` looks a system up by name:

``aeroelastic``
    The paper's simulated pitch–plunge wing, :func:`narmax.systems.aeroelastic.paper_preset` (16 true terms),
    studied with the paper's 27-term set ``additive:nu=4,nz=4,ne=4,basis=tanh`` over SNR 20, 15, 10, 5 dB and
    N = 10,000 … 80,000 (Sec. VI).
``poly-a``
    z(n) = 0.2 z(n−1) + 0.1 z(n−1) u(n−1) + 0.9 u(n−2) + e(n); u ~ U(−1, 1), e ~ N(0, 0.05²);
    candidates ``poly:nu=2,nz=2,ne=0,degree=2,umin=1`` (15 terms).
``poly-b``
    z(n) = −0.605 z(n−1) − 0.163 z(n−2)² + 0.588 u(n−1) − 0.24 u(n−2) + e(n); u ~ U(−1, 1), e ~ N(0, 0.1²);
    candidates ``poly:nu=2,nz=2,ne=0,degree=3,umin=1`` (35 terms).
``billings`` (alias ``poly-c``)
    z(n) = 0.5 z(n−1) + u(n−2) + 0.1 u(n−2)² + 0.5 e(n−1) + 0.1 u(n−1) e(n−2) + e(n); u ~ N(0, 1),
    e ~ N(0, 0.2²); candidates ``poly:nu=2,nz=2,ne=2,degree=2,umin=1`` (28 terms).
``poly-d``
    z(n) = 0.5 z(n−1) − 0.3 z(n−3) + 0.6 u(n−1) + 0.4 u(n−2) z(n−2) − 0.35 u(n−4)³ + e(n); u ~ U(−1, 1),
    e ~ N(0, 0.1²), N = 500; the cubic candidate set ``poly:nu=4,nz=4,ne=0,degree=3,umin=1`` (165 terms, so
    the full model leaves 331 of 496 rows as degrees of freedom).
``narmax-a``, ``narmax-b``, ``narmax-c``, ``narmax-d``
    NARMAX systems with moving-average and input × noise terms, studied with the full cubic set
    ``poly:nu=4,nz=4,ne=2,degree=3,umin=1`` (286 terms, :data:`NARMAX_CANDIDATES`) at N = 500 and 2,000
    (issue 12; lags and coefficients differ from Billings' example):

    * ``narmax-a``: z(n) = 0.6z(n−1) − 0.2z(n−2) + 0.8u(n−1) + 0.3u(n−1)z(n−1) + 0.4e(n−2) + 0.5u(n−2)e(n−1)
      + e(n); u ~ U(−1, 1), e ~ N(0, 0.05²);
    * ``narmax-b``: z(n) = 0.4z(n−1) + 0.7u(n−2) − 0.5u(n−1)³ + 0.5e(n−1) − 0.4e(n−2) + 0.6u(n−1)e(n−1) + e(n);
      u ~ U(−1, 1), e ~ N(0, 0.05²) (two MA terms);
    * ``narmax-c``: z(n) = 0.7z(n−1) − 0.3z(n−2) + 0.5u(n−1) + 0.2u(n−3)² + 0.35e(n−1) + 0.45u(n−2)e(n−2) + e(n);
      u ~ N(0, 1), e ~ N(0, 0.1²);
    * ``narmax-d``: ``poly-d``'s process terms + 0.4e(n−1) + 0.5u(n−3)e(n−2); u ~ U(−1, 1), e ~ N(0, 0.1²).

    The noise terms' identifiability does not depend on the noise level (a term c·e(n−k) changes the
    one-step prediction by c·e, in proportion to e), only on c and the input's spread: in the true
    model at N = 500 their t statistics are about 5–13 (e(n−2) of ``narmax-b`` and the u·e terms the
    weakest), against 3.8 for the Bonferroni level 0.05/286.
``additive-tanh``
    A(q) z(n) = 0.6 u(n−1) − 0.3 u(n−2) + tanh u(n−1) + 0.5 tanh u(n−3) + C(q) e(n): 4th-order linear
    dynamics (poles 0.8e^(±0.5i), 0.6e^(±1.4i)) driven through u and tanh u, coloured noise
    C(q) = 1 + 0.3q⁻¹ − 0.15q⁻²; u ~ U(−2.5, 2.5), e ~ N(0, 0.5²); 10 true terms of the paper's 27-term set
    ``additive:nu=4,nz=4,ne=4,basis=tanh``.  The selection speed benchmark runs it at N = 80,000, the
    accuracy benchmark at its default N = 20,000.

The selection tests and benchmarks (``tests/``, ``benchmarks/bench_selection_*.py``) draw their data from
these systems and nowhere else.

Noise level of the polynomial systems
-------------------------------------
Their noise is an *equation error* (it enters the recursion), so it cannot be added to the output afterwards
without changing the true model.  ``snr_db=None`` uses the stated standard deviation.  A finite ``snr_db`` sets
the standard deviation of the innovation e to ``sqrt(var(y0) / 10**(snr_db / 10))``, where ``y0`` is the
noise-free response to the same input: the ratio of the noise-free output's power to the innovation's power is
exactly ``snr_db``.  (For the aeroelastic system the noise is output-additive and its realised SNR is exact,
see :func:`narmax.systems.signals.add_noise_snr`.)

Random streams: the seed (integer or :class:`numpy.random.SeedSequence`) is split with ``spawn(2)`` into an
input stream and a noise stream, as in :meth:`narmax.systems.aeroelastic.AeroelasticSystem.simulate`, so an
integer seed and ``SeedSequence(seed)`` give the same realization.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
import scipy.signal

from ..data import Record
from ..errors import DataError, ParameterError
from .aeroelastic import paper_preset
from .signals import check_snr, fresh_seed_sequence

__all__ = [
    "Realization",
    "KnownSystem",
    "AeroelasticBenchmark",
    "PolynomialBenchmark",
    "get_system",
    "system_names",
    "PAPER_CANDIDATES",
    "NARMAX_CANDIDATES",
    "PAPER_SNR_DB",
    "PAPER_N",
]

#: The paper's 27-term candidate set (Eq. 22, O = [4 4 4 tanh]).
PAPER_CANDIDATES = "additive:nu=4,nz=4,ne=4,basis=tanh"
#: The full cubic candidate set with two noise lags the NARMAX benchmark systems are studied with (286 terms).
NARMAX_CANDIDATES = "poly:nu=4,nz=4,ne=2,degree=3,umin=1"
#: The paper's SNR grid in dB (Sec. VI).
PAPER_SNR_DB: tuple[float, ...] = (20.0, 15.0, 10.0, 5.0)
#: The paper's identification lengths (Sec. VI): 10,000 … 80,000 in steps of 10,000.
PAPER_N: tuple[int, ...] = tuple(range(10_000, 80_001, 10_000))


@dataclass(frozen=True)
class Realization:
    """One simulated record and the true model it was generated by.

    Unpacks as ``record, terms, coefficients = system.simulate(n, snr_db, seed)``; :attr:`u` and :attr:`z`
    give the input and output as 1-D arrays.

    Parameters
    ----------
    record : narmax.Record
        Input ``u`` and measured output ``z``.
    terms : list of str
        Canonical text of the true terms.
    coefficients : ndarray
        True coefficient of each term.
    noise : ndarray
        The realised noise ``e`` of the true model (the innovation of the polynomial systems, the
        output-additive noise of the aeroelastic system): ``z(n)`` equals the true terms evaluated with
        this ``e`` plus ``e(n)``.
    candidates : str
        The candidate-set spec the system is studied with (:attr:`KnownSystem.default_candidates`).
    """

    record: Record
    terms: list[str]
    coefficients: np.ndarray
    noise: np.ndarray
    candidates: str

    def __iter__(self) -> Iterator[Any]:
        """Iterate over ``(record, terms, coefficients)`` so a realization unpacks as a triple."""
        return iter((self.record, self.terms, self.coefficients))

    @property
    def u(self) -> np.ndarray:
        """The input as a 1-D array (every benchmark system has one input); a writable copy."""
        return self.record.u[:, 0].copy()

    @property
    def z(self) -> np.ndarray:
        """The measured output; a writable copy (the record's arrays are read-only)."""
        return self.record.z.copy()


class KnownSystem:
    """Interface of a system with known structure (see the module docstring)."""

    name: str = ""
    description: str = ""
    default_candidates: str = ""
    default_snr_db: tuple[float | None, ...] = ()
    default_n: tuple[int, ...] = ()

    def truth(self) -> tuple[list[str], np.ndarray]:
        """True terms and coefficients.

        Returns
        -------
        terms : list of str
            Canonical term texts.
        coefficients : ndarray
            Their coefficients.
        """
        raise NotImplementedError

    @property
    def min_samples(self) -> int:
        """Smallest record length :meth:`simulate` accepts."""
        raise NotImplementedError

    def simulate(self, n: int, snr_db: float | None, seed: int | np.random.SeedSequence) -> Realization:
        """Simulate one realization.

        Parameters
        ----------
        n : int
            Number of samples.
        snr_db : float or None
            Signal-to-noise ratio in dB; ``None`` for the system's stated noise level (noise-free for the
            aeroelastic system).
        seed : int or numpy.random.SeedSequence
            Random source of the input and the noise.

        Returns
        -------
        Realization
            ``(record, terms, coefficients)``.
        """
        raise NotImplementedError

    def to_dict(self) -> dict[str, Any]:
        """JSON description of the system (part of a study's configuration).

        Returns
        -------
        dict
            Name, description, true terms and coefficients and the simulation settings.
        """
        terms, coefs = self.truth()
        return {
            "name": self.name,
            "description": self.description,
            "true_terms": list(terms),
            "true_coefficients": [float(c) for c in coefs],
        }

    def __repr__(self) -> str:
        """Short description."""
        return f"<{type(self).__name__} {self.name!r}: {self.description}>"


def _check_n(n: Any, minimum: int) -> int:
    if isinstance(n, bool) or not isinstance(n, int | np.integer):
        raise DataError(f"n must be an integer number of samples, got {n!r}")
    if n < minimum:
        raise DataError(f"n = {n} samples is too few: need at least {minimum}")
    return int(n)


# ============================================================================ aeroelastic


class AeroelasticBenchmark(KnownSystem):
    """The paper's simulated aeroelastic system (:func:`~narmax.systems.aeroelastic.paper_preset`).

    Parameters
    ----------
    **overrides : Any
        Arguments of :func:`narmax.systems.aeroelastic.paper_preset` (e.g. ``fs``); they are recorded in
        :meth:`to_dict`.
    """

    name = "aeroelastic"
    description = "pitch-plunge wing, Hammerstein 0.3u+tanh(u), paper preset (Kukreja Sec. V-VI)"
    default_candidates = PAPER_CANDIDATES
    default_snr_db = PAPER_SNR_DB
    default_n = PAPER_N

    def __init__(self, **overrides: Any) -> None:
        self._overrides = dict(overrides)
        self._system = paper_preset(**overrides)
        truth = self._system.narmax_truth()
        self._terms = list(truth.terms)
        self._coefs = np.asarray(truth.coefficients, dtype=float)

    @property
    def system(self) -> Any:
        """The underlying :class:`~narmax.systems.aeroelastic.AeroelasticSystem`."""
        return self._system

    @property
    def min_samples(self) -> int:
        """Smallest record length the simulator accepts."""
        return int(self._system.min_samples)

    def truth(self) -> tuple[list[str], np.ndarray]:
        """True terms and coefficients (derived from the discretised system, 16 terms).

        Returns
        -------
        terms : list of str
            Canonical term texts.
        coefficients : ndarray
            Their coefficients.
        """
        return list(self._terms), self._coefs.copy()

    def simulate(self, n: int, snr_db: float | None, seed: int | np.random.SeedSequence) -> Realization:
        """One realization: uniform white input of variance 8 rad², output noise at ``snr_db``.

        Parameters
        ----------
        n : int
            Number of samples.
        snr_db : float or None
            Output SNR in dB (realised exactly); ``None`` for noise-free data.
        seed : int or numpy.random.SeedSequence
            Random source.

        Returns
        -------
        Realization
            ``(record, terms, coefficients)``.
        """
        sim = self._system.simulate(n, snr_db, seed)
        return Realization(sim.to_record(), list(self._terms), self._coefs.copy(), sim.e, self.default_candidates)

    def to_dict(self) -> dict[str, Any]:
        """JSON description: name, preset, sampling rate, static map, true terms and coefficients.

        Returns
        -------
        dict
            The description.
        """
        out = super().to_dict()
        out.update(
            {
                "preset": "paper",
                "overrides": {k: v for k, v in sorted(self._overrides.items())},
                "fs": float(self._system.fs),
                "static_map": self._system.static_map.as_dict(),
                "input": "uniform white, zero mean, variance 8 rad^2",
                "noise": "Gaussian white, output-additive, realised SNR exact",
            }
        )
        return out


# ============================================================================ polynomial systems


@numba.njit(cache=True)
def _sim_poly_a(u: np.ndarray, e: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    z = np.zeros(u.size)
    for k in range(2, u.size):
        z[k] = 0.2 * z[k - 1] + 0.1 * z[k - 1] * u[k - 1] + 0.9 * u[k - 2] + e[k]
    return z


@numba.njit(cache=True)
def _sim_poly_b(u: np.ndarray, e: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    z = np.zeros(u.size)
    for k in range(2, u.size):
        z[k] = -0.605 * z[k - 1] - 0.163 * z[k - 2] ** 2 + 0.588 * u[k - 1] - 0.24 * u[k - 2] + e[k]
    return z


@numba.njit(cache=True)
def _sim_billings(u: np.ndarray, e: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    z = np.zeros(u.size)
    for k in range(2, u.size):
        z[k] = (
            0.5 * z[k - 1]
            + u[k - 2]
            + 0.1 * u[k - 2] ** 2
            + 0.5 * e[k - 1]
            + 0.1 * u[k - 1] * e[k - 2]
            + e[k]
        )
    return z


@numba.njit(cache=True)
def _sim_poly_d(u: np.ndarray, e: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    z = np.zeros(u.size)
    for k in range(4, u.size):
        z[k] = (
            0.5 * z[k - 1]
            - 0.3 * z[k - 3]
            + 0.6 * u[k - 1]
            + 0.4 * u[k - 2] * z[k - 2]
            - 0.35 * u[k - 4] ** 3
            + e[k]
        )
    return z


@numba.njit(cache=True)
def _sim_narmax_a(u: np.ndarray, e: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    z = np.zeros(u.size)
    for k in range(2, u.size):
        z[k] = (
            0.6 * z[k - 1]
            - 0.2 * z[k - 2]
            + 0.8 * u[k - 1]
            + 0.3 * u[k - 1] * z[k - 1]
            + 0.4 * e[k - 2]
            + 0.5 * u[k - 2] * e[k - 1]
            + e[k]
        )
    return z


@numba.njit(cache=True)
def _sim_narmax_b(u: np.ndarray, e: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    z = np.zeros(u.size)
    for k in range(2, u.size):
        z[k] = (
            0.4 * z[k - 1]
            + 0.7 * u[k - 2]
            - 0.5 * u[k - 1] ** 3
            + 0.5 * e[k - 1]
            - 0.4 * e[k - 2]
            + 0.6 * u[k - 1] * e[k - 1]
            + e[k]
        )
    return z


@numba.njit(cache=True)
def _sim_narmax_c(u: np.ndarray, e: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    z = np.zeros(u.size)
    for k in range(3, u.size):
        z[k] = (
            0.7 * z[k - 1]
            - 0.3 * z[k - 2]
            + 0.5 * u[k - 1]
            + 0.2 * u[k - 3] ** 2
            + 0.35 * e[k - 1]
            + 0.45 * u[k - 2] * e[k - 2]
            + e[k]
        )
    return z


@numba.njit(cache=True)
def _sim_narmax_d(u: np.ndarray, e: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    z = np.zeros(u.size)
    for k in range(4, u.size):
        z[k] = (
            0.5 * z[k - 1]
            - 0.3 * z[k - 3]
            + 0.6 * u[k - 1]
            + 0.4 * u[k - 2] * z[k - 2]
            - 0.35 * u[k - 4] ** 3
            + 0.4 * e[k - 1]
            + 0.5 * u[k - 3] * e[k - 2]
            + e[k]
        )
    return z


# additive-tanh: A(q) z = 0.6u(n-1) - 0.3u(n-2) + tanh u(n-1) + 0.5 tanh u(n-3) + C(q) e
_TANH_POLES = np.array([0.8 * np.exp(0.5j), 0.8 * np.exp(-0.5j), 0.6 * np.exp(1.4j), 0.6 * np.exp(-1.4j)])
_TANH_A = np.real(np.poly(_TANH_POLES))  # 1, A1..A4 of A(q) = 1 + A1 q^-1 + ...
_TANH_C = np.array([1.0, 0.3, -0.15])  # noise model C(q); 1/C - 1/2 is strictly positive real, so ELS converges


def _sim_additive_tanh(u: np.ndarray, e: np.ndarray) -> np.ndarray:
    x = np.zeros(u.size)
    x[1:] += 0.6 * u[:-1] + np.tanh(u[:-1])
    x[2:] += -0.3 * u[:-2]
    x[3:] += 0.5 * np.tanh(u[:-3])
    x += scipy.signal.lfilter(_TANH_C, [1.0], e)
    return scipy.signal.lfilter([1.0], _TANH_A, x)


@dataclass(frozen=True)
class _PolySpec:
    name: str
    description: str
    terms: tuple[str, ...]
    coefficients: tuple[float, ...]
    input: str  # "uniform" (on [-input_scale, input_scale]) or "normal" (standard deviation input_scale)
    noise_std: float
    candidates: str
    default_n: tuple[int, ...]
    kernel: Callable[[np.ndarray, np.ndarray], np.ndarray]  # z = kernel(u, e), from rest
    input_scale: float = 1.0


class PolynomialBenchmark(KnownSystem):
    """A NARMAX system with equation-error noise: ``poly-*``, ``billings``, ``narmax-*``, ``additive-tanh``.

    Polynomial terms, or the additive tanh terms of ``additive-tanh``; the innovation ``e`` is white
    Gaussian and enters the recursion.

    Parameters
    ----------
    spec : _PolySpec
        Internal definition; use :func:`get_system`.
    """

    default_snr_db = (None,)

    def __init__(self, spec: _PolySpec) -> None:
        self._spec = spec
        self.name = spec.name
        self.description = spec.description
        self.default_candidates = spec.candidates
        self.default_n = spec.default_n

    @property
    def min_samples(self) -> int:
        """Smallest record length the simulator accepts (10)."""
        return 10

    @property
    def noise_std(self) -> float:
        """Stated standard deviation of the innovation e."""
        return self._spec.noise_std

    def truth(self) -> tuple[list[str], np.ndarray]:
        """True terms and coefficients.

        Returns
        -------
        terms : list of str
            Canonical term texts.
        coefficients : ndarray
            Their coefficients.
        """
        return list(self._spec.terms), np.array(self._spec.coefficients, dtype=float)

    def _input(self, n: int, rng: np.random.Generator) -> np.ndarray:
        a = self._spec.input_scale
        if self._spec.input == "uniform":
            return rng.uniform(-a, a, n)
        w = rng.standard_normal(n)
        return w if a == 1.0 else a * w

    def _input_text(self) -> str:
        a = self._spec.input_scale
        if self._spec.input == "uniform":
            return f"uniform on [-{a:g}, {a:g}]"
        return "Gaussian, unit variance" if a == 1.0 else f"Gaussian, standard deviation {a:g}"

    def simulate(self, n: int, snr_db: float | None, seed: int | np.random.SeedSequence) -> Realization:
        """One realization with the stated noise level (``snr_db=None``) or at ``snr_db``.

        Parameters
        ----------
        n : int
            Number of samples (≥ 10).
        snr_db : float or None
            ``None``: innovation with the stated standard deviation; a number: innovation variance
            ``var(y0) / 10**(snr_db/10)`` with ``y0`` the noise-free response to the same input.
        seed : int or numpy.random.SeedSequence
            Random source (split into input and noise streams).

        Returns
        -------
        Realization
            ``(record, terms, coefficients)``.

        Raises
        ------
        DataError
            If ``n`` is too small or the simulation diverges.
        ParameterError
            On an invalid seed or SNR.
        """
        n = _check_n(n, self.min_samples)
        snr = check_snr(snr_db)
        ss_input, ss_noise = fresh_seed_sequence(seed).spawn(2)
        u = self._input(n, np.random.default_rng(ss_input))
        w = np.random.default_rng(ss_noise).standard_normal(n)
        if snr is None:
            std = self._spec.noise_std
        else:
            y0 = self._spec.kernel(u, np.zeros(n))
            std = math.sqrt(float(np.var(y0)) / 10.0 ** (snr / 10.0))
        e = std * w
        z = self._spec.kernel(u, e)
        if not np.all(np.isfinite(z)):
            raise DataError(f"system {self.name!r} diverged in this realization (n = {n}, snr_db = {snr_db})")
        return Realization(Record(u, z), *self.truth(), e, self.default_candidates)

    def to_dict(self) -> dict[str, Any]:
        """JSON description: name, equation, true terms and coefficients, input and noise.

        Returns
        -------
        dict
            The description.
        """
        out = super().to_dict()
        out.update(
            {
                "input": self._input_text(),
                "noise_std": self._spec.noise_std,
                "noise": "Gaussian white innovation (equation error); snr_db sets var(e) = var(y0)/10^(snr/10)",
            }
        )
        return out


_POLY_SPECS: dict[str, _PolySpec] = {
    "poly-a": _PolySpec(
        "poly-a",
        "z(n) = 0.2z(n-1) + 0.1z(n-1)u(n-1) + 0.9u(n-2) + e(n); u ~ U(-1,1), e ~ N(0, 0.05^2)",
        ("u(n-2)", "z(n-1)", "u(n-1)*z(n-1)"),
        (0.9, 0.2, 0.1),
        "uniform",
        0.05,
        "poly:nu=2,nz=2,ne=0,degree=2,umin=1",
        (1000,),
        _sim_poly_a,
    ),
    "poly-b": _PolySpec(
        "poly-b",
        "z(n) = -0.605z(n-1) - 0.163z(n-2)^2 + 0.588u(n-1) - 0.24u(n-2) + e(n); u ~ U(-1,1), e ~ N(0, 0.1^2)",
        ("u(n-1)", "u(n-2)", "z(n-1)", "z(n-2)^2"),
        (0.588, -0.24, -0.605, -0.163),
        "uniform",
        0.1,
        "poly:nu=2,nz=2,ne=0,degree=3,umin=1",
        (500,),
        _sim_poly_b,
    ),
    "billings": _PolySpec(
        "billings",
        "z(n) = 0.5z(n-1) + u(n-2) + 0.1u(n-2)^2 + 0.5e(n-1) + 0.1u(n-1)e(n-2) + e(n); u ~ N(0,1), e ~ N(0, 0.2^2)",
        ("u(n-2)", "z(n-1)", "u(n-2)^2", "e(n-1)", "u(n-1)*e(n-2)"),
        (1.0, 0.5, 0.1, 0.5, 0.1),
        "normal",
        0.2,
        "poly:nu=2,nz=2,ne=2,degree=2,umin=1",
        (2000,),
        _sim_billings,
    ),
    "poly-d": _PolySpec(
        "poly-d",
        "z(n) = 0.5z(n-1) - 0.3z(n-3) + 0.6u(n-1) + 0.4u(n-2)z(n-2) - 0.35u(n-4)^3 + e(n); u ~ U(-1,1), "
        "e ~ N(0, 0.1^2); 165 cubic candidates",
        ("u(n-1)", "z(n-1)", "z(n-3)", "u(n-2)*z(n-2)", "u(n-4)^3"),
        (0.6, 0.5, -0.3, 0.4, -0.35),
        "uniform",
        0.1,
        "poly:nu=4,nz=4,ne=0,degree=3,umin=1",
        (500,),
        _sim_poly_d,
    ),
    "narmax-a": _PolySpec(
        "narmax-a",
        "z(n) = 0.6z(n-1) - 0.2z(n-2) + 0.8u(n-1) + 0.3u(n-1)z(n-1) + 0.4e(n-2) + 0.5u(n-2)e(n-1) + e(n); "
        "u ~ U(-1,1), e ~ N(0, 0.05^2); 286 cubic candidates with ne=2",
        ("u(n-1)", "z(n-1)", "z(n-2)", "u(n-1)*z(n-1)", "e(n-2)", "u(n-2)*e(n-1)"),
        (0.8, 0.6, -0.2, 0.3, 0.4, 0.5),
        "uniform",
        0.05,
        NARMAX_CANDIDATES,
        (500, 2000),
        _sim_narmax_a,
    ),
    "narmax-b": _PolySpec(
        "narmax-b",
        "z(n) = 0.4z(n-1) + 0.7u(n-2) - 0.5u(n-1)^3 + 0.5e(n-1) - 0.4e(n-2) + 0.6u(n-1)e(n-1) + e(n); "
        "u ~ U(-1,1), e ~ N(0, 0.05^2); 286 cubic candidates with ne=2",
        ("u(n-2)", "z(n-1)", "u(n-1)^3", "e(n-1)", "e(n-2)", "u(n-1)*e(n-1)"),
        (0.7, 0.4, -0.5, 0.5, -0.4, 0.6),
        "uniform",
        0.05,
        NARMAX_CANDIDATES,
        (500, 2000),
        _sim_narmax_b,
    ),
    "narmax-c": _PolySpec(
        "narmax-c",
        "z(n) = 0.7z(n-1) - 0.3z(n-2) + 0.5u(n-1) + 0.2u(n-3)^2 + 0.35e(n-1) + 0.45u(n-2)e(n-2) + e(n); "
        "u ~ N(0,1), e ~ N(0, 0.1^2); 286 cubic candidates with ne=2",
        ("u(n-1)", "z(n-1)", "z(n-2)", "u(n-3)^2", "e(n-1)", "u(n-2)*e(n-2)"),
        (0.5, 0.7, -0.3, 0.2, 0.35, 0.45),
        "normal",
        0.1,
        NARMAX_CANDIDATES,
        (500, 2000),
        _sim_narmax_c,
    ),
    "narmax-d": _PolySpec(
        "narmax-d",
        "z(n) = 0.5z(n-1) - 0.3z(n-3) + 0.6u(n-1) + 0.4u(n-2)z(n-2) - 0.35u(n-4)^3 + 0.4e(n-1) + 0.5u(n-3)e(n-2) "
        "+ e(n); u ~ U(-1,1), e ~ N(0, 0.1^2); poly-d's process terms, 286 cubic candidates with ne=2",
        ("u(n-1)", "z(n-1)", "z(n-3)", "u(n-2)*z(n-2)", "u(n-4)^3", "e(n-1)", "u(n-3)*e(n-2)"),
        (0.6, 0.5, -0.3, 0.4, -0.35, 0.4, 0.5),
        "uniform",
        0.1,
        NARMAX_CANDIDATES,
        (500, 2000),
        _sim_narmax_d,
    ),
    "additive-tanh": _PolySpec(
        "additive-tanh",
        "A(q)z(n) = 0.6u(n-1) - 0.3u(n-2) + tanh u(n-1) + 0.5 tanh u(n-3) + C(q)e(n); poles 0.8e^(+-0.5i), "
        "0.6e^(+-1.4i); C(q) = 1 + 0.3q^-1 - 0.15q^-2; u ~ U(-2.5,2.5), e ~ N(0, 0.5^2)",
        (
            "u(n-1)", "u(n-2)", "z(n-1)", "z(n-2)", "z(n-3)", "z(n-4)",
            "e(n-1)", "e(n-2)", "tanh[u(n-1)]", "tanh[u(n-3)]",
        ),
        (0.6, -0.3, *(float(a) for a in -_TANH_A[1:]), *(float(c) for c in _TANH_C[1:]), 1.0, 0.5),
        "uniform",
        0.5,
        "additive:nu=4,nz=4,ne=4,basis=tanh",
        (20_000,),
        _sim_additive_tanh,
        input_scale=2.5,
    ),
}

_ALIASES = {"poly-c": "billings"}


def system_names() -> list[str]:
    """Names accepted by :func:`get_system` (without aliases).

    Returns
    -------
    list of str
        ``["additive-tanh", "aeroelastic", "billings", "narmax-a", "narmax-b", "narmax-c", "narmax-d", "poly-a",
        "poly-b", "poly-d"]``.
    """
    return sorted(["aeroelastic", *_POLY_SPECS])


def get_system(name: str) -> KnownSystem:
    """The known-structure system called ``name`` (one shared instance per process).

    Parameters
    ----------
    name : str
        ``"aeroelastic"``, ``"poly-a"``, ``"poly-b"``, ``"billings"`` (alias ``"poly-c"``), ``"poly-d"``,
        ``"narmax-a"`` … ``"narmax-d"``, ``"additive-tanh"``; case-insensitive.

    Returns
    -------
    KnownSystem
        The system.

    Raises
    ------
    ParameterError
        For an unknown name.
    """
    if not isinstance(name, str):
        raise ParameterError(f"system name must be a string, got {name!r}")
    key = name.strip().lower()
    key = _ALIASES.get(key, key)
    if key != "aeroelastic" and key not in _POLY_SPECS:
        raise ParameterError(
            f"unknown system {name!r} (known: {', '.join(system_names())}; alias poly-c = billings)"
        )
    return _make_system(key)


@functools.cache
def _make_system(key: str) -> KnownSystem:
    if key == "aeroelastic":
        return AeroelasticBenchmark()
    return PolynomialBenchmark(_POLY_SPECS[key])
