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
@click.argument("path", metavar="DATA", type=click.Path(dir_okay=False))
@data_options()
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
@click.option("--json", "json_path", type=click.Path(dir_okay=False), help="Write the result JSON here.")
@click.option("--model-out", type=click.Path(dir_okay=False), help="Write the model JSON (load with NarmaxModel.load).")
@click.option("--report", "report_path", type=click.Path(dir_okay=False),
              help="Write the self-contained HTML report here (as narmax report).")
@limit_options("max_candidates", "max_memory")
def fit(path: str, data: DataOptions, spec: str, method: str, alpha: float, n_bootstrap: int, seed: int,
        max_iter: int, estimator: str, operating_point: str, json_path: str | None, model_out: str | None,
        report_path: str | None) -> None:
    """Structure detection (or, with --method none, estimation of the whole candidate set) on DATA.

    DATA is a CSV, MAT or Parquet file.
    """
    from ..estimator import NarmaxRegressor, fit_result_dict
    from ..report import fit_provenance
    from .report import data_options_dict, fit_report_html

    t0 = time.perf_counter()
    outputs = Outputs(inputs={"DATA": path, "--validation": data.validation})
    outputs.file("--json", json_path)
    outputs.file("--model-out", model_out)
    outputs.file("--report", report_path, suffixes=(".html", ".htm"))
    data.check()
    check_method(method)
    outputs.check()
    loaded = data.load(path)
    record, val_rec = loaded.identification, loaded.validation
    cset = _candidate_set(spec, record)
    data.check_lengths(loaded, cset.max_lag(), "the candidates")
    val = None if val_rec is None else [val_rec]
    est = NarmaxRegressor(candidates=cset, method=method, alpha=alpha, n_bootstrap=n_bootstrap, seed=seed,
                          max_iter=max_iter, method_options={"estimator": estimator}, operating_point=operating_point)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        est.fit([record])
    messages = [str(w.message) for w in caught]
    result = fit_result_dict(est, [record], val, elapsed_s=time.perf_counter() - t0)
    stability = est.stability_
    if not stability.bounded:
        messages.append(stability.message())
    echo_warnings(messages)
    result["warnings"] = messages
    result["provenance"] = fit_provenance([path], [data.validation] if data.validation else [],
                                          data_options_dict(data), candidates_spec=cset.spec, seed=seed)
    html = None
    if report_path:
        html = fit_report_html(result, est.model_, record, val_rec, path, data, loaded.offset)
    click.echo(est.model_.equation())
    click.echo(f"identification: {fit_line(result['fit'])}")
    if val is not None:
        click.echo(f"validation:     {fit_line(result['validation_fit'])}")
    with outputs:
        outputs.json("--json", result)
        outputs.text("--model-out", est.model_.to_json(indent=2))
        if html is not None:
            outputs.text("--report", html)


def _candidate_set(spec: str, record: Any) -> Any:
    """The candidate set of ``spec``, refused by the size limits before it is generated."""
    from ..candidates import count_spec, parse_spec
    from ..limits import check_design

    check_design(record.n_samples, count_spec(spec, record.n_inputs, check=False), f"candidate spec {spec!r}")
    return parse_spec(spec, record.n_inputs)
