"""The demo study: simulate the paper's aeroelastic system, detect its structure, compare with the truth.

:func:`run_demo` does the work of ``narmax demo`` (:mod:`narmax.cli.demo` prints its result).
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..candidates import parse_spec
from ..estimator import NarmaxRegressor
from ..model import NarmaxModel
from ..systems.aeroelastic import NarmaxTruth, paper_preset
from ..systems.benchmarks import PAPER_CANDIDATES
from .classify import classify_structure

__all__ = ["FIGURES", "PAPER_CANDIDATES", "run_demo", "truth_equation"]


#: The figures of the demo, written to its output folder.
FIGURES = ("fig2_io_slice.png", "validation_free_run.png")


def run_demo(out_dir: str | Path, *, n: int = 20000, snr_db: float = 10.0, seed: int = 0,
             method: str = "bootstrap", n_bootstrap: int = 100, plots: bool = True,
             figure_paths: Mapping[str, str | Path] | None = None) -> dict[str, Any]:
    """Simulate, detect the structure from the paper's 27-term set, validate on fresh data, write figures.

    Parameters
    ----------
    out_dir : str or Path
        Folder for the figures (created if needed; unused with ``plots=False``).
    n : int, default 20000
        Samples of the identification and of the validation record.
    snr_db : float, default 10.0
        Output signal-to-noise ratio in dB.
    seed : int, default 0
        Seed of the identification record and of the method; the validation record uses an independent one.
    method : str, default "bootstrap"
        Structure-detection method.
    n_bootstrap : int, default 100
        Bootstrap replicates B.
    plots : bool, default True
        Write ``fig2_io_slice.png`` and ``validation_free_run.png`` (:data:`FIGURES`) to ``out_dir``.
    figure_paths : mapping, optional
        Where to write each figure of :data:`FIGURES` instead (e.g. temporary files the command moves into
        ``out_dir`` afterwards); ``result["figures"]`` still names the files in ``out_dir``.

    Returns
    -------
    dict
        Detected and true terms, verdict, fit on identification and validation data, figure paths.
    """
    t0 = time.perf_counter()
    system = paper_preset()
    ident = system.simulate(n, snr_db, seed)
    valid = system.simulate(n, snr_db, seed + 1_000_003)  # independent input and noise
    truth = system.narmax_truth()
    # the demo compares the detected structure with the truth: the method's significance choice
    est = NarmaxRegressor(candidates=PAPER_CANDIDATES, method=method, n_bootstrap=n_bootstrap, seed=seed,
                          select="significance")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        est.fit([ident.to_record()])
    model = est.model_
    verdict = classify_structure(model.term_names, truth.terms).to_dict()
    val_rec = valid.to_record()
    result: dict[str, Any] = {
        "n": n, "snr_db": snr_db, "seed": seed, "fs": system.fs, "method": method,
        "candidates": parse_spec(PAPER_CANDIDATES).texts,
        "detected_terms": model.term_names, "detected_coefficients": model.coefficients.tolist(),
        "true_terms": list(truth.terms), "true_coefficients": np.asarray(truth.coefficients).tolist(),
        **verdict,
        "identification_fit": model.fit_metrics([ident.to_record()]),
        "validation_fit": model.fit_metrics([val_rec]),
        "equation": model.equation(), "true_equation": truth_equation(truth),
        "warnings": sorted({str(w.message) for w in caught}),
    }
    if plots:
        from .. import plots as P

        out = Path(out_dir)
        if figure_paths is None:
            out.mkdir(parents=True, exist_ok=True)
        where = {name: Path(figure_paths[name]) if figure_paths else out / name for name in FIGURES}
        t = np.arange(valid.n) / system.fs
        P.plot_io_slice(np.arange(ident.n) / system.fs, ident.u, ident.z, ident.y, where[FIGURES[0]], seconds=50)
        pred = model.evaluate([val_rec])
        P.plot_measured_vs_predicted(t, val_rec.z, pred.free_run, where[FIGURES[1]])
        result["figures"] = [str(out / name) for name in FIGURES]
    result["elapsed_s"] = time.perf_counter() - t0
    return result


def truth_equation(truth: NarmaxTruth) -> str:
    """The true model as an equation ``z(n) = …`` in the notation of :meth:`narmax.NarmaxModel.equation`.

    Parameters
    ----------
    truth : NarmaxTruth
        The exact NARMAX representation (:meth:`narmax.systems.aeroelastic.AeroelasticSystem.narmax_truth`).

    Returns
    -------
    str
        The equation.
    """
    return NarmaxModel(list(truth.terms), np.asarray(truth.coefficients)).equation()
