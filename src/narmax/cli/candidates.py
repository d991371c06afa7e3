"""``narmax candidates``: list a candidate set (contract §2-3)."""

from __future__ import annotations

import click

from .limits import limit_options
from .output import Outputs

__all__ = ["candidates"]


@click.command("candidates")
@click.argument("spec")
@click.option("--inputs", "n_inputs", type=click.IntRange(min=1), default=1, show_default=True,
              help="Number of input channels.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False), help="Write {spec, terms, count} here.")
@limit_options("max_candidates")
def candidates(spec: str, n_inputs: int, json_path: str | None) -> None:
    """List the candidate set of SPEC (poly:…, additive:…, terms:…)."""
    from ..candidates import parse_spec

    outputs = Outputs()
    outputs.file("--json", json_path)
    outputs.check()
    cset = parse_spec(spec, n_inputs)
    for t in cset.texts:
        click.echo(t)
    click.echo(f"# {len(cset)} terms", err=True)
    with outputs:
        outputs.json("--json", {"spec": cset.spec, "terms": cset.texts, "count": len(cset)})
