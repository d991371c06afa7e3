"""The flight-test-like scenario (Sec. VII): an identification and a cross-validation record.

:func:`flight_test_scenario` simulates the AAW-like experiment — random-phase multisines in 3–35 Hz at
200 Hz, a scaled tanh static map, the acceleration's feedthrough kept, and a validation "sensor on the
other wing" with its own gain and low-pass — and returns a :class:`FlightTestScenario`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import scipy.signal

from ...data import Record
from ...errors import ParameterError
from ..signals import add_noise_snr, as_generator, check_snr, fresh_seed_sequence
from .parameters import AeroelasticParameters
from .simulator import AeroelasticSystem, SimulationResult
from .truth import NarmaxTruth

__all__ = ["FLIGHT_AMPLITUDE", "FLIGHT_TANH_SCALE", "FLIGHT_C_LIN", "FlightTestScenario", "flight_test_scenario"]


FLIGHT_AMPLITUDE = 0.8
"""Peak multisine amplitude (rad) of the flight-test scenario: below 1, as in the paper's Fig. 4."""

FLIGHT_TANH_SCALE = 0.3
"""Tanh input scale ν of the flight-test scenario (the scale of Eq. 23's ``tanh[u(n),0.3]``)."""

FLIGHT_C_LIN = 2.4
"""Linear weight of the flight-test static map: variance-balanced against ``tanh(u/0.3)``."""


@dataclass(frozen=True)
class FlightTestScenario:
    """A flight-test-like identification/cross-validation pair (mirrors paper Sec. VII).

    Attributes
    ----------
    identification : narmax.data.Record
        Record for structure detection ("left-wing sensor").
    validation : narmax.data.Record
        Cross-validation record ("right-wing sensor": independent multisine phases and noise,
        sensor gain and filter differ).
    truth : NarmaxTruth
        Exact NARMAX model of the identification record (the validation sensor deviates from it).
    system : AeroelasticSystem
        The simulated system.
    identification_data, validation_data : SimulationResult
        Full simulation results (``y`` of the validation data is the validation sensor's noise-free
        output).
    info : dict
        Settings: amplitudes, crest factors, sensor gain and filter, SNR, seed.
    """

    identification: Record
    validation: Record
    truth: NarmaxTruth
    system: AeroelasticSystem
    identification_data: SimulationResult
    validation_data: SimulationResult
    info: dict[str, Any]


def flight_test_scenario(
    seed: int,
    n: int = 5200,
    fs: float = 200.0,
    snr_db: float = 20.0,
    *,
    amplitude: float = FLIGHT_AMPLITUDE,
    tanh_scale: float = FLIGHT_TANH_SCALE,
    c_lin: float = FLIGHT_C_LIN,
    c_tanh: float = 1.0,
    feedthrough: str = "include",
    validation_gain: float = 0.95,
    validation_cutoff_hz: float | None = 60.0,
    f_band: Sequence[float] = (3.0, 35.0),
    parameters: AeroelasticParameters | None = None,
) -> FlightTestScenario:
    """Flight-test-like data mirroring the AAW experiment of Sec. VII.

    Both records are random-phase multisines in 3–35 Hz generated at ``2·fs`` (400 Hz) over
    ``n/fs`` seconds (26 s) and decimated by 2, so ``n`` = 5,200 samples at 200 Hz each, scaled to a
    peak of ``amplitude`` (< 1, as in Fig. 4).  Because the input stays below 1, an unscaled tanh is
    nearly linear on it; the static map is therefore ``c_lin·u + c_tanh·tanh(u/0.3)``, whose
    canonical terms are ``tanh[u(n-k),0.3]`` (the scale of Eq. 23).  The default ``feedthrough``
    ``"include"`` keeps the acceleration's direct feedthrough, giving lag-0 terms ``u(n)`` and
    ``tanh[u(n),0.3]`` as in Eq. 23.

    The validation record plays the "sensor on the other wing": independent multisine phases and
    noise, the noise-free output multiplied by ``validation_gain`` and passed through a first-order
    Butterworth low-pass at ``validation_cutoff_hz`` (sensor/anti-alias dynamics) before the noise is
    added at the same SNR.  So the true model does not explain the validation data perfectly.

    Parameters
    ----------
    seed : int
        Seed; identification and validation streams are spawned from ``SeedSequence(seed)``.
    n : int, default 5200
        Samples per record.
    fs : float, default 200.0
        Sampling rate in Hz (after decimation).
    snr_db : float, default 20.0
        Output SNR of both records, dB.
    amplitude : float, default 0.8
        Peak input amplitude, rad.
    tanh_scale : float, default 0.3
        Tanh input scale ν.
    c_lin : float, default 2.4
        Linear weight of the static map (≈ variance balance with ``tanh(u/0.3)`` at peak 0.8).
    c_tanh : float, default 1.0
        Tanh weight.
    feedthrough : {"include", "drop", "delay"}, default "include"
        Feedthrough option of the system.
    validation_gain : float, default 0.95
        Gain of the validation sensor relative to the identification sensor.
    validation_cutoff_hz : float or None, default 60.0
        Cut-off of the validation sensor's first-order low-pass; ``None`` for no filter.
    f_band : (float, float), default (3.0, 35.0)
        Multisine band in Hz.
    parameters : AeroelasticParameters, optional
        Physical parameters.

    Returns
    -------
    FlightTestScenario
        Records, truth, system and settings.

    Raises
    ------
    ParameterError
        On invalid settings (non-finite SNR, non-positive gain, cut-off at or above Nyquist, …).
    DataError
        If ``n`` is too small.
    """
    snr = check_snr(snr_db)
    if snr is None:
        raise ParameterError("flight_test_scenario needs a finite snr_db")
    ss = fresh_seed_sequence(seed)
    seed_int = None if isinstance(seed, np.random.SeedSequence) else int(seed)
    system = AeroelasticSystem(
        parameters=parameters,
        fs=fs,
        static_map="linear+tanh",
        c_lin=c_lin,
        c_tanh=c_tanh,
        tanh_scale=tanh_scale,
        feedthrough=feedthrough,
    )
    if not (math.isfinite(float(validation_gain)) and validation_gain > 0):
        raise ParameterError(f"validation_gain must be positive and finite, got {validation_gain!r}")
    if validation_cutoff_hz is not None and not (0 < validation_cutoff_hz < system.fs / 2):
        raise ParameterError(
            f"validation_cutoff_hz must lie in (0, {system.fs / 2:g}) Hz, got {validation_cutoff_hz!r}"
        )
    f_lo, f_hi = (float(x) for x in f_band)
    ss_ident, ss_valid, ss_valid_noise = ss.spawn(3)
    options = {"f_lo": f_lo, "f_hi": f_hi, "amplitude": amplitude, "phases": "random"}
    ident = system.simulate(n, snr, ss_ident, input="multisine", input_options=options)
    ident = replace(ident, seed=seed_int)
    clean = system.simulate(n, None, ss_valid, input="multisine", input_options=options)
    y_v = float(validation_gain) * clean.y
    if validation_cutoff_hz is not None:
        bf, af = scipy.signal.butter(1, validation_cutoff_hz, fs=system.fs)
        y_v = scipy.signal.lfilter(bf, af, y_v)
    z_v, e_v = add_noise_snr(y_v, snr, rng=as_generator(ss_valid_noise))
    valid = SimulationResult(
        u=clean.u,
        v=clean.v,
        y=y_v,
        z=z_v,
        e=e_v,
        fs=system.fs,
        snr_db=snr,
        seed=seed_int,
        input_kind="multisine",
    )
    info = {
        "n": int(ident.n),
        "fs": system.fs,
        "duration_s": ident.n / system.fs,
        "generation_fs": 2.0 * system.fs,
        "decimate": 2,
        "band_hz": [f_lo, f_hi],
        "amplitude": float(amplitude),
        "crest_factor_identification": float(np.max(np.abs(ident.u)) / np.sqrt(np.mean(ident.u**2))),
        "crest_factor_validation": float(np.max(np.abs(valid.u)) / np.sqrt(np.mean(valid.u**2))),
        "static_map": system.static_map.as_dict(),
        "feedthrough": feedthrough,
        "validation_gain": float(validation_gain),
        "validation_cutoff_hz": validation_cutoff_hz,
        "snr_db": snr,
        "seed": seed_int,
    }
    return FlightTestScenario(
        identification=ident.to_record(),
        validation=valid.to_record(),
        truth=system.narmax_truth(),
        system=system,
        identification_data=ident,
        validation_data=valid,
        info=info,
    )
