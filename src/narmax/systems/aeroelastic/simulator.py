"""The simulator: :class:`AeroelasticSystem` (static map → pitch–plunge LTI → output noise) and its results.

:func:`paper_preset` is the system that reproduces the paper's 16-term true model;
:meth:`AeroelasticSystem.simulate` returns a :class:`SimulationResult` drawn from input and noise streams
spawned from one seed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...data import Record
from ...errors import DataError, ParameterError
from ..signals import add_noise_snr, check_snr, fresh_seed_sequence, multisine, uniform_white
from .discretisation import DiscreteModel, discretise
from .parameters import DEFAULT_FS, DISCRETISATIONS, FEEDTHROUGH_OPTIONS, AeroelasticParameters, _choices, _params
from .static_map import StaticMap, _as_static_map
from .structure import Mode, modes, state_space
from .truth import NarmaxTruth, derive_truth

__all__ = ["SimulationResult", "AeroelasticSystem", "paper_preset"]


@dataclass(frozen=True)
class SimulationResult:
    """One simulated input/output realisation.

    Attributes
    ----------
    u : ndarray
        Input (control-surface deflection β, rad).
    v : ndarray
        Static map output ``f(u)``.
    y : ndarray
        Noise-free output (plunge acceleration, m/s²).
    z : ndarray
        Measured output ``y + e``.
    e : ndarray
        Realised measurement noise (zeros for a noise-free simulation).
    fs : float
        Sampling rate, Hz.
    snr_db : float or None
        Requested SNR (``None``: noise-free).
    seed : int or None
        Seed the realisation was generated from (``None`` when a SeedSequence was given).
    input_kind : str
        ``"uniform"``, ``"multisine"`` or ``"array"``.
    """

    u: np.ndarray
    v: np.ndarray
    y: np.ndarray
    z: np.ndarray
    e: np.ndarray
    fs: float
    snr_db: float | None
    seed: int | None
    input_kind: str

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.u.size)

    @property
    def t(self) -> np.ndarray:
        """Sample times in s."""
        return np.arange(self.n) / self.fs

    def to_record(self) -> Record:
        """The identification record ``Record(u, z, fs)``.

        Returns
        -------
        narmax.data.Record
            Input ``u`` and measured output ``z``.
        """
        return Record(self.u, self.z, self.fs)


class AeroelasticSystem:
    """The paper's simulated aeroelastic Hammerstein system (Sec. V–VI).

    Static map ``f`` → 4th-order pitch–plunge LTI (output plunge acceleration), discretised at
    ``fs`` → output-additive Gaussian white noise.  The defaults are the paper preset: static map
    ``"linear+tanh"`` (0.3·u + tanh u), ZOH, ``feedthrough="drop"``, ``fs = 20 Hz``, which gives the
    paper's 16-term true model (z, u, tanh[u] and e at lags 1–4).

    Parameters
    ----------
    parameters : AeroelasticParameters, optional
        Physical parameters (Table 1 defaults).
    fs : float, default 20.0
        Sampling rate in Hz (the paper gives none; see docs/aeroelastic.md for the choice).
    static_map : {"linear+tanh", "tanh", "linear"} or StaticMap, default "linear+tanh"
        Static input nonlinearity.
    c_lin, c_tanh : float, optional
        Weights of the static map (defaults of :class:`StaticMap`).
    tanh_scale : float, default 1.0
        Input scale ν of the tanh: ``tanh(u/ν)``.
    discretisation : {"zoh", "tustin"}, default "zoh"
        Discretisation method.
    feedthrough : {"drop", "include", "delay"}, default "drop"
        Treatment of the acceleration's direct feedthrough (see :func:`discretise`).
    allow_unstable : bool, default False
        Accept a fluttering parameter set.

    Raises
    ------
    ParameterError
        On a non-positive ``fs``, unknown option names, invalid weights or an unstable system.
    """

    def __init__(
        self,
        *,
        parameters: AeroelasticParameters | None = None,
        fs: float = DEFAULT_FS,
        static_map: str | StaticMap = "linear+tanh",
        c_lin: float | None = None,
        c_tanh: float | None = None,
        tanh_scale: float = 1.0,
        discretisation: str = "zoh",
        feedthrough: str = "drop",
        allow_unstable: bool = False,
    ) -> None:
        try:
            fs_val = float(fs)
        except (TypeError, ValueError):
            raise ParameterError(f"sampling rate fs must be a positive number of Hz, got {fs!r}") from None
        if not (math.isfinite(fs_val) and fs_val > 0):
            raise ParameterError(f"sampling rate fs must be positive and finite, got {fs!r}")
        if discretisation not in DISCRETISATIONS:
            raise ParameterError(
                f"unknown discretisation {discretisation!r} (expected one of {_choices(DISCRETISATIONS)})"
            )
        if feedthrough not in FEEDTHROUGH_OPTIONS:
            raise ParameterError(
                f"unknown feedthrough option {feedthrough!r} (expected one of "
                f"{', '.join(map(repr, FEEDTHROUGH_OPTIONS))})"
            )
        self._parameters = _params(parameters)
        self._fs = fs_val
        self._static_map = _as_static_map(static_map, c_lin, c_tanh, tanh_scale)
        self._discretisation = discretisation
        self._feedthrough = feedthrough
        self._allow_unstable = bool(allow_unstable)
        self._continuous = state_space(self._parameters, allow_unstable=self._allow_unstable)
        self._discrete = discretise(
            *self._continuous, 1.0 / fs_val, method=discretisation, feedthrough=feedthrough
        )
        self._truth = derive_truth(self._discrete, self._static_map)

    # ------------------------------------------------------------------ presets and properties
    @classmethod
    def paper(cls, fs: float = DEFAULT_FS, **overrides: Any) -> AeroelasticSystem:
        """The preset that reproduces the paper's 16-term true model.

        ``"linear+tanh"`` static map with the default weights, ZOH, ``feedthrough="drop"``.

        Parameters
        ----------
        fs : float, default 20.0
            Sampling rate in Hz.
        **overrides : Any
            Any other constructor argument.

        Returns
        -------
        AeroelasticSystem
            The system.
        """
        kwargs: dict[str, Any] = {"static_map": "linear+tanh", "discretisation": "zoh", "feedthrough": "drop"}
        kwargs.update(overrides)
        return cls(fs=fs, **kwargs)

    def __repr__(self) -> str:
        """Short description."""
        return (
            f"AeroelasticSystem(fs={self._fs:g}, static_map={self._static_map.formula()!r}, "
            f"discretisation={self._discretisation!r}, feedthrough={self._feedthrough!r})"
        )

    @property
    def parameters(self) -> AeroelasticParameters:
        """The physical parameters."""
        return self._parameters

    @property
    def fs(self) -> float:
        """Sampling rate, Hz."""
        return self._fs

    @property
    def dt(self) -> float:
        """Sampling interval, s."""
        return 1.0 / self._fs

    @property
    def static_map(self) -> StaticMap:
        """The static input map."""
        return self._static_map

    @property
    def discretisation(self) -> str:
        """Discretisation method (``"zoh"`` or ``"tustin"``)."""
        return self._discretisation

    @property
    def feedthrough(self) -> str:
        """Feedthrough option (``"drop"``, ``"include"`` or ``"delay"``)."""
        return self._feedthrough

    @property
    def continuous(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Physical continuous state space ``(A, B, C, D)`` with the acceleration's true ``D``."""
        return tuple(m.copy() for m in self._continuous)  # type: ignore[return-value]

    @property
    def continuous_discretised(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The continuous model that is discretised: ``D`` is zero for ``feedthrough="drop"``."""
        a_mat, b_mat, c_mat, d_mat = self.continuous
        if self._feedthrough == "drop":
            d_mat = np.zeros_like(d_mat)
        return a_mat, b_mat, c_mat, d_mat

    @property
    def discrete(self) -> DiscreteModel:
        """The discretised LTI block (state space and transfer function)."""
        return self._discrete

    def modes(self) -> tuple[Mode, ...]:
        """Modal frequencies (Hz) and damping ratios.

        Returns
        -------
        tuple of Mode
            Sorted by natural frequency.
        """
        return modes(self._parameters)

    def narmax_truth(self) -> NarmaxTruth:
        """Exact NARMAX representation, derived from the discretised transfer function.

        Returns
        -------
        NarmaxTruth
            Terms (canonical text), coefficients and the discrete ``num``/``den``; unpacks as
            ``(terms, coefficients)``.
        """
        return self._truth

    @property
    def min_samples(self) -> int:
        """Smallest accepted record length: maximum lag + number of true terms + 1."""
        return self._truth.max_lag + len(self._truth) + 1

    # ------------------------------------------------------------------ simulation
    def _input(
        self,
        n: int | None,
        input: str | np.ndarray,
        options: Mapping[str, Any],
        ss_input: np.random.SeedSequence,
    ) -> tuple[np.ndarray, str]:
        if isinstance(input, str):
            if n is None:
                raise DataError(f"the number of samples n is required for input={input!r}")
            if input == "uniform":
                variance = options.get("variance", 8.0)
                extra = sorted(set(options) - {"variance"})
                if extra:
                    raise ParameterError(f"unknown option(s) for the uniform input: {', '.join(extra)}")
                return uniform_white(n, variance, rng=np.random.default_rng(ss_input)), "uniform"
            if input == "multisine":
                opts = {
                    "f_lo": 3.0,
                    "f_hi": min(35.0, 0.35 * self._fs),
                    "amplitude": 1.0,
                    "phases": "random",
                }
                extra = sorted(set(options) - set(opts))
                if extra:
                    raise ParameterError(f"unknown option(s) for the multisine input: {', '.join(extra)}")
                opts.update(options)
                ms = multisine(
                    fs_gen=2.0 * self._fs,
                    duration=n / self._fs,
                    decimate=2,
                    rng=np.random.default_rng(ss_input),
                    **opts,
                )
                return ms.signal[:n], "multisine"
            raise ParameterError(f"unknown input {input!r} (expected 'uniform', 'multisine' or an array)")
        u = np.asarray(input, dtype=float)
        if u.ndim != 1:
            raise DataError(f"input array must be 1-D, got shape {u.shape}")
        if n is not None and u.size != n:
            raise DataError(f"input array has {u.size} samples but n = {n}")
        if not np.all(np.isfinite(u)):
            raise DataError("input array contains non-finite values")
        return u.copy(), "array"

    def simulate(
        self,
        n: int | None,
        snr_db: float | None,
        seed: int | np.random.SeedSequence,
        input: str | np.ndarray = "uniform",
        input_options: Mapping[str, Any] | None = None,
    ) -> SimulationResult:
        """Simulate one realisation from rest.

        The input and the noise come from independent streams spawned from
        ``np.random.SeedSequence(seed)``: the same seed gives the same data.  The noise-free output
        is ``lfilter(num, den, f(u))`` (identical, to round-off, to the discrete state space), so
        the difference equation of :meth:`narmax_truth` holds from the first sample.

        Parameters
        ----------
        n : int or None
            Number of samples (``None``: the length of an input array).
        snr_db : float or None
            Output SNR ``10·log10(var(y)/var(e))`` in dB, realised exactly; ``None`` for noise-free.
        seed : int or SeedSequence
            Seed of the realisation.
        input : {"uniform", "multisine"} or array_like, default "uniform"
            ``"uniform"``: the paper's white uniform input (variance 8); ``"multisine"``: random-phase
            multisine generated at ``2·fs`` and decimated by 2 (band 3 Hz … min(35, 0.35·fs) Hz,
            peak 1); an array: that input.
        input_options : mapping, optional
            ``{"variance": …}`` for the uniform input; ``f_lo``, ``f_hi``, ``amplitude``, ``phases``
            for the multisine.

        Returns
        -------
        SimulationResult
            ``u``, ``v = f(u)``, ``y``, ``z``, ``e``, ``fs``, … with :meth:`SimulationResult.to_record`.

        Raises
        ------
        DataError
            If ``n`` is smaller than :attr:`min_samples` or an input array is invalid.
        ParameterError
            On a non-finite SNR, an invalid seed or an unknown input kind or option.
        """
        snr = check_snr(snr_db)
        ss = fresh_seed_sequence(seed)
        seed_int = None if isinstance(seed, np.random.SeedSequence) else int(seed)
        if n is not None:
            if isinstance(n, bool) or not isinstance(n, int | np.integer):
                raise DataError(f"n must be an integer number of samples, got {n!r}")
            n = int(n)
        ss_input, ss_noise = ss.spawn(2)
        u, kind = self._input(n, input, dict(input_options or {}), ss_input)
        if u.size < self.min_samples:
            raise DataError(
                f"n = {u.size} samples is too few for the true model (maximum lag {self._truth.max_lag}, "
                f"{len(self._truth)} terms): need at least {self.min_samples}"
            )
        v = self._static_map(u)
        y = self._discrete.filter(v)
        if snr is None:
            e = np.zeros_like(y)
            z = y.copy()
        else:
            z, e = add_noise_snr(y, snr, rng=np.random.default_rng(ss_noise))
        return SimulationResult(
            u=u, v=v, y=y, z=z, e=e, fs=self._fs, snr_db=snr, seed=seed_int, input_kind=kind
        )

    # ------------------------------------------------------------------ reporting
    def to_json_dict(self, snr_db: float | None = None, seed: int | None = None) -> dict[str, Any]:
        """JSON-serialisable description (the ``simulate --json`` document of the contract).

        Parameters
        ----------
        snr_db : float or None, optional
            SNR of the realisation described.
        seed : int or None, optional
            Seed of the realisation described.

        Returns
        -------
        dict
            Keys ``parameters`` (value, unit, description, source of every physical parameter),
            ``fs``, ``continuous`` (``A``, ``B``, ``C``, ``D`` of the model that is discretised,
            ``D_physical``, ``state``, ``input``, ``output``), ``discrete`` (``num``, ``den``,
            ``dt``, ``method``, ``feedthrough``, ``input_lags``, ``convention``), ``true_terms``,
            ``true_coefficients``, ``snr_db``, ``seed``, ``static_map``, ``discretisation``,
            ``feedthrough``, ``modes``, ``noise``.
        """
        a_mat, b_mat, c_mat, d_mat = self.continuous_discretised
        d_phys = self._continuous[3]
        return {
            "system": "aeroelastic pitch-plunge Hammerstein model (Kukreja, Sec. V)",
            "parameters": self._parameters.as_dict(),
            "fs": self._fs,
            "continuous": {
                "A": a_mat.tolist(),
                "B": b_mat.tolist(),
                "C": c_mat.tolist(),
                "D": d_mat.tolist(),
                "D_physical": d_phys.tolist(),
                "state": ["h", "alpha", "h_dot", "alpha_dot"],
                "input": "static map output f(beta)",
                "output": "plunge acceleration h_ddot (m/s^2)",
            },
            "discrete": {
                "num": self._discrete.num.tolist(),
                "den": self._discrete.den.tolist(),
                "dt": self._discrete.dt,
                "method": self._discrete.method,
                "feedthrough": self._feedthrough,
                "input_lags": list(self._discrete.input_lags),
                "convention": "coefficients of z^-k, k = 0, 1, ... (scipy.signal.lfilter)",
            },
            "true_terms": list(self._truth.terms),
            "true_coefficients": self._truth.coefficients.tolist(),
            "snr_db": None if snr_db is None else float(snr_db),
            "seed": None if seed is None else int(seed),
            "static_map": self._static_map.as_dict(),
            "discretisation": self._discretisation,
            "feedthrough": self._feedthrough,
            "modes": [m.as_dict() for m in self.modes()],
            "noise": "Gaussian white, output-additive (z = y + e), realised SNR exact",
        }

    def conditioning(self, n: int = 20000, snr_db: float = 10.0, seed: int = 0) -> dict[str, Any]:
        """Numerical conditioning of the true model at this sampling rate.

        Parameters
        ----------
        n : int, default 20000
            Record length used for the regressor matrix.
        snr_db : float, default 10.0
            SNR of the realisation.
        seed : int, default 0
            Seed of the realisation (uniform input of variance 8).

        Returns
        -------
        dict
            ``fs``; ``samples_per_period`` (fs / damped frequency, per mode); ``max_pole_modulus``
            and ``min_pole_distance_to_1`` of the AR polynomial roots; ``b_over_a`` =
            ‖num‖₂ / ‖den[1:]‖₂; ``cond`` (2-norm condition number of the true-term regressor
            matrix with measured z and realised e), ``cond_normalised`` (same, unit-norm
            columns), and ``min_abs_t_oracle`` / ``weakest_term``: the smallest noncentrality
            ``|θ_true| / se(θ̂)`` (expected |t|) of the true coefficients in a least-squares fit of
            the true terms with the realised noise known — an optimistic detectability proxy, not
            a detection rate.
        """
        sim = self.simulate(n, snr_db, seed)
        psi = self._truth.regressor_matrix(sim.u, sim.z, sim.e)
        target = sim.z[self._truth.max_lag :]
        u_svd, sv, vt = np.linalg.svd(psi, full_matrices=False)
        theta = vt.T @ ((u_svd.T @ target) / sv)
        resid = target - psi @ theta
        sigma2 = float(resid @ resid) / (psi.shape[0] - psi.shape[1])
        var_theta = sigma2 * np.sum((vt.T / sv) ** 2, axis=1)  # diag of σ² (ΨᵀΨ)⁻¹
        # noncentrality |θ_true| / se(θ̂): the expected |t| of each true term, free of the draw's luck
        t_abs = np.abs(self._truth.coefficients) / np.sqrt(var_theta)
        sv_norm = np.linalg.svd(psi / np.linalg.norm(psi, axis=0), compute_uv=False)
        weakest = int(np.argmin(t_abs))
        poles = self._discrete.poles
        return {
            "fs": self._fs,
            "samples_per_period": [self._fs / m.damped_frequency_hz for m in self.modes()],
            "max_pole_modulus": float(np.max(np.abs(poles))),
            "min_pole_distance_to_1": float(np.min(np.abs(1.0 - poles))),
            "b_over_a": float(np.linalg.norm(self._discrete.num) / np.linalg.norm(self._discrete.den[1:])),
            "cond": float(sv[0] / sv[-1]),
            "cond_normalised": float(sv_norm[0] / sv_norm[-1]),
            "min_abs_t_oracle": float(t_abs[weakest]),
            "weakest_term": self._truth.terms[weakest],
        }


def paper_preset(fs: float = DEFAULT_FS, **overrides: Any) -> AeroelasticSystem:
    """The system that reproduces the paper's 16-term true model (see :meth:`AeroelasticSystem.paper`).

    Parameters
    ----------
    fs : float, default 20.0
        Sampling rate in Hz.
    **overrides : Any
        Any other :class:`AeroelasticSystem` argument.

    Returns
    -------
    AeroelasticSystem
        ``"linear+tanh"`` map (0.3·u + tanh u), ZOH, ``feedthrough="drop"``.
    """
    return AeroelasticSystem.paper(fs, **overrides)
