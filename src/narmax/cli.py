"""The ``narmax`` command line (contract §3).

Every command exits 0 on success and, on bad input, prints one line ``error: …`` to stderr and
exits 2 — never a traceback.  Output files are written atomically, so a failed command leaves none
behind.
"""

from __future__ import annotations

import sys
import time
import warnings

import click

from . import __version__
from .errors import NarmaxError

__all__ = ["main", "cli"]


def _fail(message: str) -> None:
    raise click.ClickException(message)


def _write_json(path: str | None, payload: dict) -> None:
    if path:
        from .io import atomic_write_json

        atomic_write_json(path, payload)


def _split(text: str | None) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()] if text else []


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="narmax")
def cli() -> None:
    """NARMAX identification with structure detection (bootstrap, t-test, stepwise, FROLS)."""


# --------------------------------------------------------------------------- candidates


@cli.command()
@click.argument("spec")
@click.option("--inputs", "n_inputs", type=click.IntRange(min=1), default=1, show_default=True,
              help="Number of input channels.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False), help="Write {spec, terms, count} here.")
def candidates(spec: str, n_inputs: int, json_path: str | None) -> None:
    """List the candidate set of SPEC (poly:…, additive:…, terms:…)."""
    from .candidates import parse_spec

    cset = parse_spec(spec, n_inputs)
    for t in cset.texts:
        click.echo(t)
    click.echo(f"# {len(cset)} terms", err=True)
    _write_json(json_path, {"spec": cset.spec, "terms": cset.texts, "count": len(cset)})


# --------------------------------------------------------------------------- fit


def _load(path: str, inputs: list[str], output: str, **kw):
    from .io import load_record

    return load_record(path, inputs, output, **kw)


@cli.command()
@click.argument("data", type=click.Path(dir_okay=False))
@click.option("--input", "inputs", required=True, help="Input column name(s), comma separated.")
@click.option("--output", "output", required=True, help="Output column name.")
@click.option("--candidates", "spec", default="additive:nu=4,nz=4,ne=4,basis=tanh", show_default=True,
              help="Candidate-set spec.")
@click.option("--method", default="bootstrap", show_default=True,
              help="bootstrap, ttest, stepwise, frols, frols+bootstrap or none.")
@click.option("--alpha", type=float, default=0.05, show_default=True, help="Significance level.")
@click.option("--n-bootstrap", type=int, default=100, show_default=True, help="Bootstrap replicates B.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of every random draw.")
@click.option("--validation", type=click.Path(dir_okay=False), help="Validation data file (same columns).")
@click.option("--split", type=click.IntRange(min=1), help="Identify on the first SPLIT samples, validate on the rest.")
@click.option("--decimate", type=click.IntRange(min=1), default=1, show_default=True,
              help="Anti-aliased decimation factor.")
@click.option("--remove-mean/--keep-mean", default=False, show_default=True, help="Remove column means first.")
@click.option("--max-iter", type=click.IntRange(min=1), default=50, show_default=True, help="ELS iteration limit.")
@click.option("--estimator", type=click.Choice(["auto", "els", "pem"]), default="auto", show_default=True,
              help="Estimator of models with noise terms: ELS, prediction error (Gauss-Newton), or ELS that "
                   "switches to prediction error when it does not converge.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False), help="Write the result JSON here.")
@click.option("--model-out", type=click.Path(dir_okay=False), help="Write the model JSON (load with NarmaxModel.load).")
def fit(data, inputs, output, spec, method, alpha, n_bootstrap, seed, validation, split, decimate,
        remove_mean, max_iter, estimator, json_path, model_out) -> None:
    """Structure detection (or, with --method none, estimation of the whole candidate set) on DATA.

    DATA is a CSV, MAT or Parquet file.
    """
    from .estimator import NarmaxRegressor, fit_result_dict

    t0 = time.perf_counter()
    cols = _split(inputs)
    if not cols:
        _fail("--input names no column")
    kw = {"decimate": decimate, "remove_mean": remove_mean}
    record = _load(data, cols, output, **kw)
    val = None
    if split is not None:
        from .io import split_record

        if validation:
            _fail("give either --split or --validation, not both")
        record, val_rec = split_record(record, split)
        val = [val_rec]
    if validation:
        val = [_load(validation, cols, output, **kw)]
    est = NarmaxRegressor(candidates=spec, method=method, alpha=alpha, n_bootstrap=n_bootstrap, seed=seed,
                          max_iter=max_iter, method_options={"estimator": estimator})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        est.fit([record])
    for w in caught:
        click.echo(f"warning: {w.message}", err=True)
    result = fit_result_dict(est, [record], val, elapsed_s=time.perf_counter() - t0)
    result["warnings"] = [str(w.message) for w in caught]
    click.echo(est.model_.equation())
    fit_line = ", ".join(f"{k} {v:.2f} %" for k, v in result["fit"].items())
    click.echo(f"identification: {fit_line}")
    if val is not None:
        click.echo("validation:     " + ", ".join(f"{k} {v:.2f} %" for k, v in result["validation_fit"].items()))
    _write_json(json_path, result)
    if model_out:
        est.model_.save(model_out)


# --------------------------------------------------------------------------- simulate, demo

from .demo import demo_command as _demo_command  # noqa: E402
from .demo import simulate_command as _simulate_command  # noqa: E402

cli.add_command(_simulate_command)
cli.add_command(_demo_command)


# --------------------------------------------------------------------------- entry point


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit status (0 success, 2 bad input, 130 interrupted)."""
    try:
        cli.main(args=argv, prog_name="narmax", standalone_mode=False)
    except click.exceptions.Exit as exc:
        return int(exc.exit_code)
    except click.ClickException as exc:
        click.echo(f"error: {exc.format_message()}", err=True)
        return 2
    except click.exceptions.Abort:
        click.echo("error: interrupted", err=True)
        return 130
    except KeyboardInterrupt:
        click.echo("error: interrupted (finished work is kept in the store)", err=True)
        return 130
    except NarmaxError as exc:
        click.echo(f"error: {exc}", err=True)
        return 2
    except (OSError, MemoryError) as exc:
        click.echo(f"error: {exc}", err=True)
        return 2
    return 0



from .studies.montecarlo_cli import montecarlo as _montecarlo_command  # noqa: E402

cli.add_command(_montecarlo_command)

from .studies.scale_search_cli import scale_search as _scale_search_command  # noqa: E402

cli.add_command(_scale_search_command)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
