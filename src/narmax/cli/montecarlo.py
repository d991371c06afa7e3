"""``narmax montecarlo``: the paper's Monte-Carlo protocol (Sec. VI) from the command line.

The defaults reproduce the paper: the aeroelastic system, SNR 20, 15, 10, 5 dB, N = 10,000 … 80,000 in steps
of 10,000, 100 realizations per cell, bootstrap, t-test and stepwise regression at the 95 % level, B = 100,
the 27-term additive tanh candidate set.  The study is :mod:`narmax.studies.montecarlo`.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import click

from .limits import limit_options
from .methods import METHODS_HELP, list_methods_option
from .output import Outputs, figure_suffixes
from .parsing import check_execution, parse_int_grid, parse_list, parse_method_options, parse_snr_grid

__all__ = ["montecarlo"]

#: The default of --methods, :data:`narmax.studies.montecarlo.DEFAULT_METHODS` (written out so that
#: ``narmax montecarlo --help`` does not import the study; a test keeps the two equal).
DEFAULT_METHODS_TEXT = "bootstrap,ttest,stepwise"


@click.command(name="montecarlo", context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--system", default="aeroelastic", show_default=True,
              help="Known-structure system: aeroelastic, poly-a, poly-b, poly-d, billings (alias poly-c), "
                   "narmax-a, narmax-b, narmax-c, narmax-d, additive-tanh.")
@click.option("--snr-db", "snr_text", default=None,
              help="SNR grid in dB, comma separated; 'none' = stated noise level.  "
                   "[default: the system's; aeroelastic 20,15,10,5; polynomial systems none]")
@click.option("--n", "n_text", default=None,
              help="Data lengths, comma separated or START:STOP:STEP.  "
                   "[default: the system's; aeroelastic 10000:80000:10000]")
@click.option("--runs", type=int, default=100, show_default=True, help="Realizations per (SNR, N) cell.")
@click.option("--methods", "methods_text", default=None,
              help=f"Structure-detection methods, comma separated: {METHODS_HELP}.  "
                   f"[default: {DEFAULT_METHODS_TEXT}]")
@list_methods_option
@click.option("--method-option", "method_option", multiple=True, metavar="METHOD:KEY=VALUE",
              help="Option of one method (repeatable; METHOD 'all' = every method), e.g. ttest:correction=none.")
@click.option("--levels", type=click.Choice(["paper", "library"]), default="paper", show_default=True,
              help="paper: every term tested at --alpha (Sec. VI); library: the methods' defaults (Bonferroni).")
@click.option("--alpha", type=click.FloatRange(0, 1, min_open=True, max_open=True), default=0.05, show_default=True,
              help="Significance level (0.05 = 95 %).")
@click.option("--n-bootstrap", type=click.IntRange(min=1), default=100, show_default=True,
              help="Bootstrap replicates B.")
@click.option("--candidates", "spec", default=None,
              help="Candidate-set spec.  [default: the system's; aeroelastic additive:nu=4,nz=4,ne=4,basis=tanh]")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="Study seed (SeedSequence entropy).")
@click.option("--jobs", type=int, default=1, show_default=True,
              help="Worker processes (joblib); -1 = one per CPU.  With --scheduler local: Dask workers.")
@click.option("--scheduler", default=None,
              help="Dask distributed: 'local', 'local:N' (LocalCluster), tcp://HOST:PORT or a scheduler JSON file.")
@click.option("--connect-timeout", type=click.FloatRange(min=0, min_open=True, max=3600), default=8.0,
              show_default=True, help="Seconds to wait for a remote Dask scheduler.")
@click.option("--out", "store_path", type=click.Path(dir_okay=False), default=None,
              help="Result store (SQLite); every finished realization is committed; rerun to resume.")
@click.option("--max-tasks", type=click.IntRange(min=0), default=None,
              help="Compute at most this many missing realizations, then summarise (0: summarise the store only).")
@click.option("--json", "json_path", type=click.Path(dir_okay=False), help="Write the summary JSON here.")
@click.option("--csv", "csv_path", type=click.Path(dir_okay=False), help="Write the rates table (CSV) here.")
@click.option("--terms-csv", "terms_csv_path", type=click.Path(dir_okay=False),
              help="Write the per-term selection frequencies (CSV) here.")
@click.option("--plot", "plot_path", type=click.Path(dir_okay=False), help="Write the Fig. 3-style figure here.")
@click.option("--progress/--no-progress", default=True, show_default=True, help="Progress bar (on a terminal).")
@click.option("--estimate/--no-estimate", default=True, show_default=True,
              help="Before a long study (200,000 samples in all or more), time one short realization and print an "
                   "estimate of the run time.")
@limit_options("max_candidates", "max_memory", "max_grid")
def montecarlo(system, snr_text, n_text, runs, methods_text, method_option, levels, alpha, n_bootstrap, spec, seed,
               jobs, scheduler, connect_timeout, store_path, max_tasks, json_path, csv_path, terms_csv_path,
               plot_path, progress, estimate) -> None:
    """The paper's Monte-Carlo protocol: exact/over/under rates per method, SNR and N.

    Section VI and Fig. 3 of the paper.  Every realization is simulated once and given to every method.  With
    --out, each finished realization is stored at once; rerunning the same command resumes, and a store of
    another configuration is refused.
    """
    from ..studies.montecarlo import (
        MonteCarloConfig,
        format_table,
        frequencies_csv,
        plot_rates,
        rates_csv,
        run_montecarlo,
    )

    outputs = Outputs()
    outputs.store("--out", store_path)
    outputs.file("--json", json_path)
    outputs.file("--csv", csv_path)
    outputs.file("--terms-csv", terms_csv_path)
    outputs.file("--plot", plot_path, suffixes=figure_suffixes() if plot_path else None)
    check_execution(jobs, scheduler)
    outputs.check()
    snr = parse_snr_grid(snr_text) if snr_text is not None else None
    ns = parse_int_grid(n_text) if n_text is not None else None
    methods = parse_list(DEFAULT_METHODS_TEXT if methods_text is None else methods_text, "--methods")
    if runs < 1:
        raise click.ClickException(f"--runs must be at least 1, got {runs}")
    options = parse_method_options(method_option, methods)
    config = MonteCarloConfig(system=system, snr_db=snr, n=ns, runs=runs, methods=methods, alpha=alpha,
                              n_bootstrap=n_bootstrap, candidates=spec, seed=seed, method_options=options or None,
                              levels=levels)
    if method_option:
        _check_method_options(config)
    if store_path is not None and max_tasks != 0 and Path(store_path).exists():
        from ..studies.montecarlo import STUDY_KIND
        from ..studies.store import ResultStore

        with ResultStore(store_path, config.store_identity(), STUDY_KIND):  # another study's store: refused now
            pass
    if store_path is None:
        click.echo("note: no --out store; an interruption loses every finished realization", err=True)
    click.echo(
        f"{config.n_tasks} realizations ({len(config.snr_db)} SNR x {len(config.n)} N x {config.runs} runs), "
        f"methods {', '.join(config.methods)}, "
        + (f"Dask scheduler {scheduler}" if scheduler else f"{jobs} job(s)"),
        err=True,
    )
    if estimate and scheduler is None and max_tasks != 0:
        from ..studies.montecarlo.estimate import estimate_run_time, worth_estimating

        if worth_estimating(config, max_tasks):
            guess = estimate_run_time(config, jobs=jobs, tasks=max_tasks)
            resumed = store_path is not None and Path(store_path).exists()
            click.echo(replace(guess, resumed=resumed).message(), err=True)
    summary = run_montecarlo(config, jobs=jobs, scheduler=scheduler, store_path=store_path, progress=progress,
                             max_tasks=max_tasks, connect_timeout=connect_timeout)
    click.echo(format_table(summary), nl=False)
    t = summary["timing"]
    click.echo(
        f"elapsed {summary['elapsed_s']:.1f} s; {t['tasks_run']} realization(s) computed now; "
        f"peak worker memory {t['max_peak_rss_mb']:.0f} MB" + (f"; store {store_path}" if store_path else ""),
        err=True,
    )
    with outputs:
        outputs.json("--json", summary)
        outputs.text("--csv", rates_csv(summary))
        outputs.text("--terms-csv", frequencies_csv(summary))
        if plot_path:
            plot_rates(summary, outputs.stage("--plot"))


def _check_method_options(config) -> None:
    """Try the given method options on one tiny realization, so that a bad option is refused before the study."""
    from dataclasses import replace

    from ..studies.montecarlo import realization_task

    short = replace(config, snr_db=config.snr_db[:1], n=(min(config.n),), runs=1, n_bootstrap=2)
    realization_task(short.tasks()[0][1])  # raises ParameterError for an unknown or malformed option
