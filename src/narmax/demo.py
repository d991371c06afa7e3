"""``narmax simulate`` and ``narmax demo``: the paper's simulated aeroelastic system end to end."""

from __future__ import annotations

import time
import warnings
from pathlib import Path
from typing import Any

import click
import numpy as np
import pandas as pd

from .candidates import parse_spec
from .estimator import NarmaxRegressor
from .studies.classify import classify_structure

__all__ = ["simulate_command", "demo_command", "run_demo"]

PAPER_CANDIDATES = "additive:nu=4,nz=4,ne=4,basis=tanh"


def _system_from_options(fs, static_map, discretisation, feedthrough, allow_unstable):
    from .systems.aeroelastic import AeroelasticSystem

    return AeroelasticSystem(fs=fs, static_map=static_map, discretisation=discretisation,
                             feedthrough=feedthrough, allow_unstable=allow_unstable)


def _write_record_csv(path: str | Path, columns: dict[str, np.ndarray]) -> None:
    from .io import write_table

    write_table(pd.DataFrame(columns), path)


@click.group("simulate")
def simulate_command() -> None:
    """Simulate a system and write its data and exact NARMAX truth."""


@simulate_command.command("aeroelastic")
@click.option("--n", "n", type=click.IntRange(min=1), default=20000, show_default=True, help="Samples.")
@click.option("--snr-db", type=float, default=10.0, show_default=True, help="Output SNR in dB (power ratio).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of input and noise.")
@click.option("--fs", type=float, default=20.0, show_default=True, help="Sampling rate in Hz.")
@click.option("--static-map", type=click.Choice(["linear+tanh", "tanh", "linear"]), default="linear+tanh",
              show_default=True, help="Static input nonlinearity.")
@click.option("--discretisation", type=click.Choice(["zoh", "tustin"]), default="zoh", show_default=True)
@click.option("--feedthrough", type=click.Choice(["drop", "include", "delay"]), default="drop", show_default=True,
              help="Treatment of the acceleration's direct feedthrough (drop = the paper's 16-term truth).")
@click.option("--input", "input_kind", type=click.Choice(["uniform", "multisine"]), default="uniform",
              show_default=True, help="Excitation: uniform white (variance 8 rad^2) or multisine 3-35 Hz.")
@click.option("--allow-unstable", is_flag=True, help="Accept a parameter set that flutters.")
@click.option("--scenario", type=click.Choice(["none", "flight-test"]), default="none", show_default=True,
              help="flight-test: identification + cross-validation records at 200 Hz, 5,200 samples each.")
@click.option("--validation-out", type=click.Path(dir_okay=False),
              help="With --scenario flight-test: where to write the cross-validation record.")
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False), help="Data CSV (u, z, y).")
@click.option("--json", "json_path", type=click.Path(dir_okay=False), help="Truth and parameters JSON.")
def simulate_aeroelastic(n, snr_db, seed, fs, static_map, discretisation, feedthrough, input_kind, allow_unstable,
                         scenario, validation_out, out, json_path) -> None:
    """One realization of the paper's simulated aeroelastic system and its exact NARMAX representation."""
    from .io import atomic_write_json, to_jsonable

    if not np.isfinite(snr_db):
        raise click.ClickException(f"--snr-db must be finite, got {snr_db}")
    if scenario == "flight-test":
        from .systems.aeroelastic import flight_test_scenario

        if not validation_out:
            raise click.ClickException("--scenario flight-test needs --validation-out for the second record")
        sc = flight_test_scenario(seed, snr_db=snr_db)
        ident, val = sc.identification_data, sc.validation_data
        _write_record_csv(out, {"u": ident.u, "z": ident.z, "y": ident.y})
        _write_record_csv(validation_out, {"u": val.u, "z": val.z, "y": val.y})
        payload = sc.system.to_json_dict(snr_db=snr_db, seed=seed)
        payload["scenario"] = to_jsonable(sc.info)
        if json_path:
            atomic_write_json(json_path, to_jsonable(payload))
        click.echo(f"wrote {out} and {validation_out} ({ident.n} samples each at {sc.system.fs:g} Hz)")
        return
    system = _system_from_options(fs, static_map, discretisation, feedthrough, allow_unstable)
    if n <= system.min_samples:
        raise click.ClickException(f"--n {n} is too small for the model's lags (need more than {system.min_samples})")
    sim = system.simulate(n, snr_db, seed, input=input_kind)
    _write_record_csv(out, {"u": sim.u, "z": sim.z, "y": sim.y})
    if json_path:
        atomic_write_json(json_path, to_jsonable(system.to_json_dict(snr_db=snr_db, seed=seed)))
    truth = system.narmax_truth()
    click.echo(f"wrote {out}: {n} samples at {system.fs:g} Hz, SNR {snr_db:g} dB; true model has "
               f"{len(truth.terms)} terms")


def run_demo(out_dir: str | Path, *, n: int = 20000, snr_db: float = 10.0, seed: int = 0,
             method: str = "bootstrap", n_bootstrap: int = 100, plots: bool = True) -> dict[str, Any]:
    """Simulate, detect the structure from the paper's 27-term set, validate on fresh data, write figures.

    Returns
    -------
    dict
        Detected and true terms, verdict, fit on identification and validation data, figure paths.
    """
    from .systems.aeroelastic import paper_preset

    t0 = time.perf_counter()
    system = paper_preset()
    ident = system.simulate(n, snr_db, seed)
    valid = system.simulate(n, snr_db, seed + 1_000_003)  # independent input and noise
    truth = system.narmax_truth()
    est = NarmaxRegressor(candidates=PAPER_CANDIDATES, method=method, n_bootstrap=n_bootstrap, seed=seed)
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
        "equation": model.equation(), "true_equation": _truth_equation(truth),
        "warnings": sorted({str(w.message) for w in caught}),
    }
    if plots:
        from . import plots as P

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        t = np.arange(valid.n) / system.fs
        P.plot_io_slice(np.arange(ident.n) / system.fs, ident.u, ident.z, ident.y, out / "fig2_io_slice.png",
                        seconds=50)
        pred = model.evaluate([val_rec])
        P.plot_measured_vs_predicted(t, val_rec.z, pred.free_run, out / "validation_free_run.png")
        result["figures"] = [str(out / "fig2_io_slice.png"), str(out / "validation_free_run.png")]
    result["elapsed_s"] = time.perf_counter() - t0
    return result


def _truth_equation(truth) -> str:
    from .model import NarmaxModel

    return NarmaxModel(list(truth.terms), np.asarray(truth.coefficients)).equation()


@click.command("demo")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default="demo-output", show_default=True,
              help="Folder for the figures and demo.json.")
@click.option("--n", "n", type=click.IntRange(min=100), default=20000, show_default=True, help="Samples.")
@click.option("--snr-db", type=float, default=10.0, show_default=True, help="Output SNR in dB.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed.")
@click.option("--method", default="bootstrap", show_default=True, help="Structure-detection method.")
@click.option("--n-bootstrap", type=click.IntRange(min=1), default=100, show_default=True)
@click.option("--json", "json_path", type=click.Path(dir_okay=False), help="Also write the result JSON here.")
def demo_command(out_dir, n, snr_db, seed, method, n_bootstrap, json_path) -> None:
    """The main job: simulate the aeroelastic system, detect its structure, compare with the truth."""
    from .io import atomic_write_json, to_jsonable

    click.echo(f"Simulating the aeroelastic pitch-plunge system: N = {n}, SNR = {snr_db:g} dB, seed {seed} ...")
    res = run_demo(out_dir, n=n, snr_db=snr_db, seed=seed, method=method, n_bootstrap=n_bootstrap)
    click.echo(f"Structure detection: {method}, 27 candidate terms ({PAPER_CANDIDATES})\n")
    click.echo(f"True model ({len(res['true_terms'])} terms):\n  {res['true_equation']}\n")
    click.echo(f"Detected model ({len(res['detected_terms'])} terms):\n  {res['equation']}\n")
    click.echo(f"Verdict: {res['verdict'].upper()}")
    if res["missing"]:
        click.echo(f"  missing true terms: {', '.join(res['missing'])}")
    if res["spurious"]:
        click.echo(f"  spurious terms:     {', '.join(res['spurious'])}")
    for label, key in (("identification", "identification_fit"), ("validation (fresh data)", "validation_fit")):
        f = res[key]
        click.echo(f"Percent fit, {label}: free-run VAF {f['free_run_vaf']:.1f} %, one-step VAF "
                   f"{f['one_step_vaf']:.1f} %, free-run NRMSE fit {f['free_run_nrmse_fit']:.1f} %")
    for w in res["warnings"]:
        click.echo(f"warning: {w}", err=True)
    payload = to_jsonable(res)
    atomic_write_json(Path(out_dir) / "demo.json", payload)
    if json_path:
        atomic_write_json(json_path, payload)
    click.echo(f"Figures and demo.json in {out_dir}/ ({res['elapsed_s']:.1f} s)")
