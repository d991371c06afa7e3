"""``narmax simulate aeroelastic``: one realization of the paper's simulated system and its truth (contract §3-4)."""

from __future__ import annotations

import math
from typing import Any

import click

from .output import Outputs

__all__ = ["simulate"]


#: Suffixes the data file can have (:func:`narmax.io.write_table`).
DATA_SUFFIXES = (".csv", ".txt", ".tsv", ".parquet", ".pq")

#: Options that --scenario flight-test does not use (its records are fixed: 5,200 samples at 200 Hz).
_NOT_FLIGHT_TEST = ("n", "fs", "static_map", "discretisation", "feedthrough", "input_kind", "allow_unstable")


def _write_record(outputs: Outputs, option: str, columns: dict[str, Any]) -> None:
    import pandas as pd

    from ..io import write_table

    path = outputs.stage(option)
    if path is not None:
        write_table(pd.DataFrame(columns), path)


@click.group("simulate")
def simulate() -> None:
    """Simulate a system and write its data and exact NARMAX truth."""


@simulate.command("aeroelastic")
@click.option("--n", "n", type=click.IntRange(min=1), default=20000, show_default=True, help="Samples.")
@click.option("--snr-db", type=float, default=10.0, show_default=True, help="Output SNR in dB (power ratio).")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True, help="Seed of input and noise.")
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
def aeroelastic(n: int, snr_db: float, seed: int, fs: float, static_map: str, discretisation: str, feedthrough: str,
                input_kind: str, allow_unstable: bool, scenario: str, validation_out: str | None, out: str,
                json_path: str | None) -> None:
    """One realization of the paper's simulated aeroelastic system and its exact NARMAX representation."""
    from ..io import to_jsonable
    from ..systems.aeroelastic import AeroelasticSystem, flight_test_scenario

    if not math.isfinite(snr_db):
        raise click.ClickException(f"--snr-db must be finite, got {snr_db}")
    ctx = click.get_current_context()
    if scenario == "flight-test":
        if not validation_out:
            raise click.ClickException("--scenario flight-test needs --validation-out for the second record")
        for name in _NOT_FLIGHT_TEST:
            if ctx.get_parameter_source(name) is not click.core.ParameterSource.DEFAULT:
                option = next(p.opts[0] for p in ctx.command.params if p.name == name)
                raise click.ClickException(f"{option} does not apply to --scenario flight-test (its records are "
                                           "fixed: 5,200 samples at 200 Hz)")
    elif validation_out:
        raise click.ClickException("--validation-out needs --scenario flight-test (only that scenario has a "
                                   "second record)")
    outputs = Outputs()
    outputs.file("--out", out, suffixes=DATA_SUFFIXES)
    outputs.file("--validation-out", validation_out, suffixes=DATA_SUFFIXES)
    outputs.file("--json", json_path)
    outputs.check()
    if scenario == "flight-test":
        sc = flight_test_scenario(seed, snr_db=snr_db)
        ident, val = sc.identification_data, sc.validation_data
        payload = sc.system.to_json_dict(snr_db=snr_db, seed=seed)
        payload["scenario"] = to_jsonable(sc.info)
        with outputs:
            _write_record(outputs, "--out", {"u": ident.u, "z": ident.z, "y": ident.y})
            _write_record(outputs, "--validation-out", {"u": val.u, "z": val.z, "y": val.y})
            outputs.json("--json", to_jsonable(payload))
        click.echo(f"wrote {out} and {validation_out} ({ident.n} samples each at {sc.system.fs:g} Hz)")
        return
    system = AeroelasticSystem(fs=fs, static_map=static_map, discretisation=discretisation, feedthrough=feedthrough,
                               allow_unstable=allow_unstable)
    if n <= system.min_samples:
        raise click.ClickException(f"--n {n} is too small for the model's lags (need more than {system.min_samples})")
    sim = system.simulate(n, snr_db, seed, input=input_kind)
    with outputs:
        _write_record(outputs, "--out", {"u": sim.u, "z": sim.z, "y": sim.y})
        outputs.json("--json", to_jsonable(system.to_json_dict(snr_db=snr_db, seed=seed)))
    truth = system.narmax_truth()
    click.echo(f"wrote {out}: {n} samples at {system.fs:g} Hz, SNR {snr_db:g} dB; true model has "
               f"{len(truth.terms)} terms")
