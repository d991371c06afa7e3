"""``narmax demo``: the main job on the embedded default (contract §3).

The work is done by :func:`narmax.studies.demo.run_demo`; this module prints its result.
"""

from __future__ import annotations

import math

import click

from .limits import limit_options
from .methods import METHODS_HELP, check_method, list_methods_option
from .output import Outputs, echo_warnings

__all__ = ["demo"]


@click.command("demo")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default="demo-output", show_default=True,
              help="Folder for the figures and demo.json.")
@click.option("--n", "n", type=click.IntRange(min=100), default=20000, show_default=True, help="Samples.")
@click.option("--snr-db", type=float, default=10.0, show_default=True, help="Output SNR in dB.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True, help="Seed.")
@click.option("--method", default="bootstrap", show_default=True, help=f"Structure-detection method: {METHODS_HELP}.")
@list_methods_option
@click.option("--n-bootstrap", type=click.IntRange(min=1), default=100, show_default=True)
@click.option("--json", "json_path", type=click.Path(dir_okay=False), help="Also write the result JSON here.")
@limit_options("max_memory")
def demo(out_dir: str, n: int, snr_db: float, seed: int, method: str, n_bootstrap: int, json_path: str | None) -> None:
    """The main job: simulate the aeroelastic system, detect its structure, compare with the truth."""
    from ..candidates import count_spec
    from ..io import to_jsonable
    from ..limits import check_design
    from ..studies.demo import FIGURES, PAPER_CANDIDATES, run_demo

    if not math.isfinite(snr_db):
        raise click.ClickException(f"--snr-db must be finite, got {snr_db}")
    check_method(method)
    check_design(n, count_spec(PAPER_CANDIDATES), f"candidate spec {PAPER_CANDIDATES!r}")
    outputs = Outputs()
    outputs.folder("--out", out_dir, ("demo.json", *FIGURES))
    outputs.file("--json", json_path)
    outputs.check()
    click.echo(f"Simulating the aeroelastic pitch-plunge system: N = {n}, SNR = {snr_db:g} dB, seed {seed} ...")
    with outputs:
        figures = {name: outputs.stage("--out", name) for name in FIGURES}
        res = run_demo(out_dir, n=n, snr_db=snr_db, seed=seed, method=method, n_bootstrap=n_bootstrap,
                       figure_paths=figures)
        _report(res, method, PAPER_CANDIDATES)
        payload = to_jsonable(res)
        outputs.json("--out", payload, "demo.json")
        outputs.json("--json", payload)
    click.echo(f"Figures and demo.json in {out_dir}/ ({res['elapsed_s']:.1f} s)")


def _report(res: dict, method: str, candidates: str) -> None:
    click.echo(f"Structure detection: {method}, 27 candidate terms ({candidates})\n")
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
    echo_warnings(res["warnings"])
