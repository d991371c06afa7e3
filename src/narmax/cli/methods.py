"""The structure-detection methods in the help texts, and ``--list-methods``.

The help of ``--method`` must not import the method registry (:func:`narmax.selection.method_names`):
that loads SciPy and numba, and ``narmax fit --help`` starts without them.  So the help names the
built-in methods from :data:`BUILTIN_METHODS` (a test keeps it equal to the registry), and
``--list-methods`` asks the registry itself, which also lists methods registered by user code.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import click

__all__ = ["BUILTIN_METHODS", "METHOD_SUMMARIES", "METHODS_HELP", "methods_epilog", "list_methods_option",
           "check_method"]

#: The built-in structure-detection methods, as registered by :mod:`narmax.selection`.
BUILTIN_METHODS = ("bootstrap", "ttest", "stepwise", "frols", "frols+bootstrap", "frols+ttest", "none")

#: One line per built-in method for ``narmax fit --help`` (a test keeps its keys equal to the registry).
METHOD_SUMMARIES = {
    "bootstrap": "residual-bootstrap backward elimination (the paper's Sec. IV-C; percentile intervals)",
    "ttest": "t-test backward elimination (Sec. IV-A; t intervals)",
    "stepwise": "stepwise regression: F-to-enter / F-to-remove (Sec. IV-B)",
    "frols": "forward orthogonal least squares, error-reduction ratio, stopped by a criterion",
    "frols+bootstrap": "FROLS pre-selection, then bootstrap backward elimination",
    "frols+ttest": "FROLS pre-selection, then t-test backward elimination",
    "none": "no detection: estimate the whole candidate set",
}

#: The list of methods for the help of ``--method`` / ``--methods``.
METHODS_HELP = f"{', '.join(BUILTIN_METHODS[:-1])} or {BUILTIN_METHODS[-1]} (see --list-methods)"


def _list_methods(ctx: click.Context, _param: click.Parameter, value: bool) -> None:
    if not value or ctx.resilient_parsing:
        return
    from ..selection import method_names

    for name in method_names():
        click.echo(name)
    ctx.exit(0)


def check_method(name: str, option: str = "--method") -> None:
    """Refuse an unknown structure-detection method before any work (imports the registry).

    Parameters
    ----------
    name : str
        The option value.
    option : str, default "--method"
        The option, for the message.

    Raises
    ------
    click.ClickException
        If no method of that name is registered.
    """
    from ..selection import method_names

    known = method_names()
    if name not in known:
        raise click.ClickException(f"{option} {name!r} is not a structure-detection method (known: {', '.join(known)})")


def list_methods_option(command: Callable[..., Any]) -> Callable[..., Any]:
    """Add the eager flag ``--list-methods`` (print the registered methods, one a line, and exit).

    Parameters
    ----------
    command : callable
        The click command callback.

    Returns
    -------
    callable
        The callback with the option attached.
    """
    return click.option("--list-methods", is_flag=True, expose_value=False, is_eager=True, callback=_list_methods,
                        help="List the registered structure-detection methods and exit.")(command)


def methods_epilog() -> str:
    """The ``Methods`` block of ``narmax fit --help``: every built-in method with one line (click ``\\b`` block).

    Returns
    -------
    str
    """
    width = max(len(m) for m in BUILTIN_METHODS) + 2
    lines = ["\b", "Methods (--method; --list-methods also shows methods registered by user code):"]
    lines += [f"  {m:<{width}}{METHOD_SUMMARIES[m]}" for m in BUILTIN_METHODS]
    return "\n".join(lines)
