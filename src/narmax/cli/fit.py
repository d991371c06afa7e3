"""``narmax fit``: structure detection on a data file (contract §3-4)."""

from __future__ import annotations

import time
import warnings
from typing import Any

import click

from .data_options import DataOptions, data_options
from .limits import limit_options
from .methods import METHODS_HELP, check_method, list_methods_option, methods_epilog
from .output import Outputs, echo_warnings

__all__ = ["fit", "fit_line"]


def fit_line(fit: dict) -> str:
    """The figures of a metric dict on one line, with how the free run was started."""
    from ..metrics import FIT_KEYS

    figures = ", ".join(f"{k} {fit[k]:.2f} %" for k in FIT_KEYS)
    how = "estimated initial state" if fit.get("initial") == "estimate" else "measured initial state"
    return f"{figures} (free run from the {how})"


SPEC_HELP = """\b
Candidate specs (--candidates; docs/interface.md section 2):
  poly:nu=NU,nz=NZ,ne=NE,degree=L[,umin=0]
      every monomial up to degree L in u(n-umin)..u(n-NU), z(n-1)..z(n-NZ),
      e(n-1)..e(n-NE), and the constant 1
      e.g. poly:nu=2,nz=2,ne=2,degree=3  (120 terms)
  additive:nu=NU,nz=NZ,ne=NE,basis=B[,su=S,sz=S,se=S][,umin=0]
      the constant, every linear lagged term and B[term,scale] of each (Eq. 22);
      bases tanh, sigmoid, satlin (or one registered with narmax.register_basis)
      e.g. additive:nu=4,nz=4,ne=4,basis=tanh  (27 terms, the default)
  terms:T1;T2;...
      an explicit list of terms
      e.g. terms:1;u(n-1);z(n-1);u(n-1)^2*z(n-2);tanh[u(n-1),0.5];e(n-1)
  Several inputs: every input gets the lags of nu/umin; nuK=, uminK= override
  them for input K, e.g. poly:nu=2,nu2=1,nz=1,ne=0,degree=2 with --input a,b.
  Term notation: u(n-K) input (u1, u2, ... for several), z(n-K) output, e(n-K)
  prediction error, ^P power, * product.  narmax candidates SPEC lists a set."""


@click.command("fit", epilog=SPEC_HELP + "\n\n" + methods_epilog())
@click.argument("paths", metavar="DATA...", nargs=-1, required=True, type=click.Path(dir_okay=False))
@data_options(several=True)
@click.option("--candidates", "spec", default="additive:nu=4,nz=4,ne=4,basis=tanh", show_default=True,
              help="Candidate-set spec.")
@click.option("--method", default="bootstrap", show_default=True, help=f"Structure-detection method: {METHODS_HELP}.")
@list_methods_option
@click.option("--alpha", type=click.FloatRange(0, 1, min_open=True, max_open=True), default=0.05, show_default=True,
              help="Significance level.")
@click.option("--n-bootstrap", type=click.IntRange(min=1), default=100, show_default=True,
              help="Bootstrap replicates B.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True, help="Seed of every random draw.")
@click.option("--max-iter", type=click.IntRange(min=1), default=50, show_default=True, help="ELS iteration limit.")
@click.option("--estimator", type=click.Choice(["auto", "els", "pem", "simulation"]), default="auto",
              show_default=True,
              help="Estimator: ELS, prediction error (Gauss-Newton), ELS that switches to prediction error when it "
                   "does not converge (auto), or simulation error (decisions on auto fits, the returned model "
                   "re-estimated to minimise its free-run error).")
@click.option("--operating-point", type=click.Choice(["auto", "mean", "none"]), default="auto", show_default=True,
              help="Offsets taken out of the data: auto centres each signal whose |mean| exceeds half its std, "
                   "mean every signal, none no signal. The model reports them and works in the data's units.")
@click.option("--select", "select", type=click.Choice(["auto", "significance", "free-run"]), default="auto",
              show_default=True,
              help="Which model on the method's path is returned: its significance choice, or the one whose free run "
                   "fits validation data best (--validation, the --split part, else blocked cross-validation of "
                   "DATA). auto: free-run when there is validation data or DATA is long enough for 4 blocks of at "
                   "least 200 samples, else significance.")
@click.option("--holdout", type=float, default=None, metavar="FRACTION",
              help="With --select free-run/auto: score the path on the last FRACTION of DATA instead (given, it is "
                   "used instead of --validation/--split, which then stay independent).")
@click.option("--folds", type=int, default=None, metavar="K",
              help="With --select free-run/auto: blocked cross-validation on K contiguous blocks of DATA, each "
                   "simulated by the model fitted on the rest (default 4 without --validation/--split; given, it "
                   "is used instead of them, which then stay independent).")
@click.option("--json", "json_path", type=click.Path(dir_okay=False), help="Write the result JSON here.")
@click.option("--model-out", type=click.Path(dir_okay=False), help="Write the model JSON (load with NarmaxModel.load).")
@click.option("--report", "report_path", type=click.Path(dir_okay=False),
              help="Write the self-contained HTML report here (as narmax report).")
@limit_options("max_candidates", "max_memory")
def fit(paths: tuple[str, ...], data: DataOptions, spec: str, method: str, alpha: float, n_bootstrap: int,
        seed: int, max_iter: int, estimator: str, operating_point: str, select: str, holdout: float | None,
        folds: int | None, json_path: str | None, model_out: str | None, report_path: str | None) -> None:
    """Structure detection (or, with --method none, estimation of the whole candidate set) on DATA.

    DATA is one or several CSV, MAT or Parquet files with the same columns, one record each (separate
    experiments: no sample of one is a lag of another).  --split N cuts every file at sample N;
    --validation may be repeated.
    """
    from ..estimator import NarmaxRegressor, fit_result_dict
    from ..report import fit_provenance
    from .report import data_options_dict, fit_report_html

    t0 = time.perf_counter()
    outputs = Outputs(inputs=data.inputs_map(paths))
    outputs.file("--json", json_path)
    outputs.file("--model-out", model_out)
    outputs.file("--report", report_path, suffixes=(".html", ".htm"))
    data.check(paths)
    check_method(method)
    if holdout is not None:
        from ..selection.free_run import check_holdout

        check_holdout(holdout)
    if folds is not None:
        from ..selection.free_run import check_folds

        check_folds(folds)
        if holdout is not None:
            raise click.ClickException("give either --holdout or --folds, not both")
    outputs.check()
    loaded = data.load(paths)
    records, val = loaded.identification, loaded.validation
    cset = _candidate_set(spec, records)
    data.check_lengths(loaded, cset.max_lag(), "the candidates")
    est = NarmaxRegressor(candidates=cset, method=method, alpha=alpha, n_bootstrap=n_bootstrap, seed=seed,
                          max_iter=max_iter, method_options={"estimator": estimator}, operating_point=operating_point,
                          select=select.replace("-", "_"), holdout=holdout, folds=folds)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        est.fit(records, validation=val if holdout is None and folds is None else None)
    messages = [str(w.message) for w in caught]
    result = fit_result_dict(est, records, val, elapsed_s=time.perf_counter() - t0)
    result["data"] = data.provenance(loaded)
    stability = est.stability_
    if not stability.bounded:
        messages.append(stability.message())
    if est.selection_.info.details.get("validation") == "validation":
        messages.append("the model was chosen by its free run on the validation data, so the validation figures are "
                        "not independent of the selection (give --folds or --holdout to keep them so)")
    echo_warnings(messages)
    result["warnings"] = messages
    details = est.selection_.info.details
    if details.get("select") == "free_run":
        path = details.get("path") or []
        source = details.get("validation")
        if source == "validation":
            where = "the validation data"
        elif source == "identification":
            where = "the identification data itself (in-sample)"
        elif source == "blocked":
            where = f"{details.get('folds')} cross-validation blocks of the identification data"
        else:
            where = f"the last {details.get('holdout'):g} of the identification data"
        click.echo(f"selection by free run on {where}: {len(path)} models on the path, "
                   f"{est.model_.n_terms} terms chosen (significance: {len(details.get('significance_terms', []))})")
    result["provenance"] = fit_provenance(list(paths), list(data.validation), data_options_dict(data),
                                          candidates_spec=cset.spec, seed=seed)
    html = None
    if report_path:
        html = fit_report_html(result, est.model_, records, val, paths, data, loaded.offset)
    click.echo(est.model_.equation())
    click.echo(f"identification: {fit_line(result['fit'])}")
    if val is not None:
        click.echo(f"validation:     {fit_line(result['validation_fit'])}")
    with outputs:
        outputs.json("--json", result)
        outputs.text("--model-out", est.model_.to_json(indent=2))
        if html is not None:
            outputs.text("--report", html)


def _candidate_set(spec: str, records: list[Any]) -> Any:
    """The candidate set of ``spec``, refused by the size limits (all records together) before it is generated."""
    from ..candidates import count_spec, parse_spec
    from ..limits import check_design

    m = records[0].n_inputs
    check_design(sum(r.n_samples for r in records), count_spec(spec, m, check=False), f"candidate spec {spec!r}")
    return parse_spec(spec, m)
