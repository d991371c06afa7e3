"""``narmax scale-search``: the paper's scaled-tanh search with cross-validation (Sec. VII) on data files.

The work is done by :func:`narmax.studies.scale_search.scale_search`.
"""

from __future__ import annotations

import math
import time
from typing import Any

import click

from .data_options import DataOptions, data_options
from .limits import limit_options
from .methods import METHODS_HELP, check_method, list_methods_option
from .output import Outputs, echo_warnings
from .parsing import check_execution, parse_scale_grid

__all__ = ["scale_search"]

#: Length of the Fig. 5 slice when the sampling rate is unknown (≈ 10 s at the paper's 200 Hz).
DEFAULT_SLICE_SAMPLES = 2000


def _fmt(v: Any, digits: int = 2) -> str:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return "n/a"
    return f"{f:.{digits}f}" if math.isfinite(f) else ("diverged" if f < 0 else "inf")


def _fit_line(fit: dict[str, Any]) -> str:
    return (
        f"VAF free-run {_fmt(fit['free_run_vaf'])} %, one-step {_fmt(fit['one_step_vaf'])} %; "
        f"NRMSE fit free-run {_fmt(fit['free_run_nrmse_fit'])} %, one-step {_fmt(fit['one_step_nrmse_fit'])} %"
    )


#: The figures of --plots; the last only for a grid of more than one model.
PLOT_NAMES = ("records.png", "validation.png", "residuals.png", "residuals_validation.png", "scale_search.png")


def _write_plots(
    outputs: Outputs, result: Any, ident: Any, valid: Any, offset: int, select: str, slice_len: float | None
) -> None:
    from .. import plots

    def path(name: str) -> Any:
        return outputs.stage("--plots", name)

    model = result.best_model()
    plots.plot_records(ident, path("records.png"), title="identification record (cf. Fig. 4)")
    t, label = plots.record_time(valid, start=offset)
    pred = model.evaluate(valid)
    zhat = pred.free_run if select == "free_run" else pred.one_step
    vaf = result.best["validation_fit"][f"{select}_vaf"]
    length = slice_len if slice_len is not None else (10.0 if valid.fs else float(DEFAULT_SLICE_SAMPLES))
    length = min(length, float(t[-1] - t[0]))
    plots.plot_validation(t, valid.z, zhat, path("validation.png"), seconds=length, kind=select, vaf=vaf,
                          xlabel=label, ylabel=valid.output_column, title="cross-validation record (cf. Fig. 5)")
    plots.plot_residual_tests(model.residual_tests(ident), path("residuals.png"),
                              title="residual validity tests, identification record (95 % bands)")
    plots.plot_residual_tests(model.residual_tests(valid), path("residuals_validation.png"),
                              title="residual validity tests, validation record (95 % bands)")
    if len(result.grid) > 1:
        plots.plot_scale_search(result.frame(), path("scale_search.png"), select=select, best=result.best_scales,
                                collapsed=result.collapsed)


@click.command("scale-search", context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("ident", metavar="ID", type=click.Path(dir_okay=False))
@data_options(validation_required=True)
@click.option("--fs", type=float, metavar="HZ", help="Sampling rate of the files in Hz (before decimation).")
@click.option("--nu", type=click.IntRange(min=0), default=4, show_default=True, help="Largest input lag.")
@click.option("--nz", type=click.IntRange(min=0), default=4, show_default=True, help="Largest output lag.")
@click.option("--ne", type=click.IntRange(min=0), default=4, show_default=True, help="Largest error lag.")
@click.option("--umin", type=click.IntRange(min=0), default=0, show_default=True,
              help="Smallest input lag (0: u(n) is a candidate).")
@click.option("--scales", default="0.1:1.0:0.1", show_default=True, metavar="START:STOP:STEP",
              help="Tanh scale factors of input, output and error (also a list 0.1,0.3 or one value).")
@click.option("--su", metavar="SCALES", help="Input scales (overrides --scales).")
@click.option("--sz", metavar="SCALES", help="Output scales (overrides --scales).")
@click.option("--se", metavar="SCALES", help="Error scales (overrides --scales).")
@click.option("--method", default="bootstrap", show_default=True, help=f"Structure-detection method: {METHODS_HELP}.")
@list_methods_option
@click.option("--alpha", type=click.FloatRange(0, 1, min_open=True, max_open=True), default=0.05, show_default=True,
              help="Significance level.")
@click.option("--n-bootstrap", type=click.IntRange(min=1), default=100, show_default=True,
              help="Bootstrap replicates B.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="Study seed (each scale combination gets its own stream).")
@click.option("--max-iter", type=click.IntRange(min=1), default=50, show_default=True, help="ELS iteration limit.")
@click.option("--select", type=click.Choice(["free_run", "one_step"]), default="free_run", show_default=True,
              help="Which cross-validated VAF picks the winner (free_run: the model reproducing the record from "
                   "the input alone).")
@click.option("--max-terms", type=click.IntRange(min=1), metavar="K",
              help="Parsimony constraint: only models with at most K terms can win.")
@click.option("--top", type=click.IntRange(min=1), default=10, show_default=True,
              help="Length of the ranking in BEST.json (and 5 printed).")
@click.option("--jobs", type=int, default=1, show_default=True, help="Worker processes (-1: one per CPU).")
@click.option("--scheduler", metavar="ADDR",
              help="Dask scheduler: local, local:N, tcp://HOST:PORT or a scheduler file.")
@click.option("--out", "store", type=click.Path(dir_okay=False), metavar="STORE",
              help="Result store (SQLite); an interrupted search resumes from it.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False), metavar="BEST.json",
              help="Write the winner's fit JSON plus scales, select and ranking here.")
@click.option("--model-out", type=click.Path(dir_okay=False), help="Write the winning model (NarmaxModel.load).")
@click.option("--plots", "plots_dir", type=click.Path(file_okay=False), metavar="DIR",
              help="Write the figures (Fig. 4, Fig. 5, residual tests, VAF map) here.")
@click.option("--slice", "slice_len", type=float, metavar="LEN",
              help="Length of the Fig. 5 slice: seconds with a known sampling rate, else samples "
                   f"[default: 10 s or {DEFAULT_SLICE_SAMPLES} samples].")
@click.option("--progress/--no-progress", default=True, show_default=True, help="Progress bar (on a terminal).")
@limit_options("max_candidates", "max_memory", "max_grid")
def scale_search(
    ident: str,
    data: DataOptions,
    fs: float | None,
    nu: int,
    nz: int,
    ne: int,
    umin: int,
    scales: str,
    su: str | None,
    sz: str | None,
    se: str | None,
    method: str,
    alpha: float,
    n_bootstrap: int,
    seed: int,
    max_iter: int,
    select: str,
    max_terms: int | None,
    top: int,
    jobs: int,
    scheduler: str | None,
    store: str | None,
    json_path: str | None,
    model_out: str | None,
    plots_dir: str | None,
    slice_len: float | None,
    progress: bool,
) -> None:
    """Scaled-tanh structure detection with cross-validation over a grid of scale factors.

    Section VII of the paper.  For every combination of the tanh scales of input, output and error (default
    10 x 10 x 10 = 1,000), detect the structure of the additive candidate set on ID and measure the
    cross-validated percent fit on VAL (or on the part of ID after --split).  The model with the highest
    validation VAF (--select) wins.  ID and VAL are CSV, MAT or Parquet files.
    """
    from ..limits import check_grid_size
    from ..studies.scale_search import scale_search as run_search

    t0 = time.perf_counter()
    data.check()
    check_execution(jobs, scheduler)
    check_method(method)
    if umin > nu:
        raise click.ClickException(f"--umin {umin} is larger than --nu {nu}: no input lags are left")
    if slice_len is not None and not (math.isfinite(slice_len) and slice_len > 0):
        raise click.ClickException(f"--slice must be a positive number, got {slice_len:g}")
    own = {"su": su, "sz": sz, "se": se}
    axes = {k: parse_scale_grid(v or scales, f"--{k}" if v else "--scales") for k, v in own.items()}
    sizes = [len(axes["su"]), len(axes["sz"]) if nz else 1, len(axes["se"]) if ne else 1]
    n_models = math.prod(sizes)
    check_grid_size(n_models, "the scale grid (" + " x ".join(map(str, sizes)) + ")")
    outputs = Outputs(inputs={"ID": ident, **({"--validation": data.validation[0]} if data.validation else {})})
    outputs.store("--out", store)
    outputs.file("--json", json_path)
    outputs.file("--model-out", model_out)
    outputs.folder("--plots", plots_dir, PLOT_NAMES if n_models > 1 else PLOT_NAMES[:-1])
    outputs.check()
    loaded = data.load(ident, fs=fs)
    (record,), (val,), offset = loaded.identification, loaded.validation, loaded.offset
    data.check_lengths(loaded, max(nu, nz, ne), "the candidates (--nu, --nz, --ne)")

    n_cand = 1 + 2 * (record.n_inputs * (nu - umin + 1) + nz + ne) if umin <= nu else 0
    click.echo(f"scale search: {n_models} models of {n_cand} candidates, method {method}, "
               f"identification {record.n_samples} samples, validation {val.n_samples} samples", err=True)
    result = run_search(
        record, val, nu=nu, nz=nz, ne=ne, umin=umin, su=axes["su"], sz=axes["sz"], se=axes["se"], method=method,
        select=select, max_terms=max_terms, alpha=alpha, n_bootstrap=n_bootstrap, seed=seed, max_iter=max_iter,
        jobs=jobs, scheduler=scheduler, store=store, progress=progress,
    )
    best = result.best
    model = result.best_model()
    s = best["scales"]
    click.echo(f"{len(result.grid)} models, {result.n_failed} failed, {result.n_computed} computed now, "
               f"{result.elapsed_s:.1f} s")
    shown = {k: ("-" if k in result.collapsed else f"{v:g}") for k, v in s.items()}
    click.echo(f"winner (highest validation {select.replace('_', '-')} VAF"
               + (f", at most {max_terms} terms" if max_terms else "")
               + f"): su={shown['u']} sz={shown['z']} se={shown['e']}, {best['n_terms']} terms")
    click.echo(model.equation())
    click.echo(model.summary())
    click.echo("identification: " + _fit_line(best["fit"]))
    click.echo("validation:     " + _fit_line(best["validation_fit"]))
    echo_warnings(best.get("warnings", []))
    header = ["rank", "su", "sz", "se", "terms", "val free-run VAF", "val one-step VAF"]
    click.echo(" ".join(f"{h:>{w}}" for h, w in zip(header, (4, 5, 5, 5, 5, 17, 17), strict=True)))
    for entry in result.ranking(min(5, top)):
        sc = {k: ("-" if k in result.collapsed else f"{v:g}") for k, v in entry["scales"].items()}
        click.echo(f"{entry['rank']:>4} {sc['u']:>5} {sc['z']:>5} {sc['e']:>5} {entry['n_terms']:>5} "
                   f"{_fmt(entry['validation_free_run_vaf'], 3):>17} {_fmt(entry['validation_one_step_vaf'], 3):>17}")

    payload = result.best_json(top)
    params = click.get_current_context().params
    payload["search"]["options"] = {k: v for k, v in params.items() if v is not None}
    payload["search"]["total_elapsed_s"] = time.perf_counter() - t0
    with outputs:
        outputs.json("--json", payload)
        outputs.text("--model-out", model.to_json(indent=2))
        if plots_dir:
            _write_plots(outputs, result, record, val, offset, select, slice_len)
    if plots_dir:
        for name in PLOT_NAMES if len(result.grid) > 1 else PLOT_NAMES[:-1]:
            click.echo(f"wrote {outputs.destination('--plots', name)}", err=True)
