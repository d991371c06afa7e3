"""Options that raise the size limits of :mod:`narmax.limits`: ``--max-candidates``, ``--max-memory``, ``--max-grid``.

:func:`limit_options` adds them to a command; a given value is in effect for the rest of the command call
(also in its worker processes) and is undone when the call ends.  Without the option the environment
variables ``NARMAX_MAX_CANDIDATES``, ``NARMAX_MAX_MEMORY`` and ``NARMAX_MAX_GRID``, else the defaults, apply.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import click

__all__ = ["limit_options"]

_HELP = {
    "max_candidates": ("--max-candidates", "N", "Refuse candidate sets of more terms [default: 100,000, or "
                                                "NARMAX_MAX_CANDIDATES]."),
    "max_memory": ("--max-memory", "SIZE", "Refuse fits whose regressor matrix (samples x candidates x 8 bytes) "
                                           "needs more memory, e.g. 8G [default: 2G, or NARMAX_MAX_MEMORY]."),
    "max_grid": ("--max-grid", "N", "Refuse grids (models, realizations) of more points [default: 100,000, or "
                                    "NARMAX_MAX_GRID]."),
}


def _apply(name: str) -> Callable[[click.Context, click.Parameter, Any], None]:
    def callback(ctx: click.Context, param: click.Parameter, value: Any) -> None:
        if value is None or ctx.resilient_parsing:
            return
        from ..errors import NarmaxError
        from ..limits import reset_limits, set_limits_for_context

        try:
            token = set_limits_for_context(**{name: value})
        except NarmaxError as exc:
            raise click.BadParameter(str(exc).replace(f"{name} must", "must"), ctx=ctx, param=param) from None
        ctx.call_on_close(lambda: reset_limits(token))

    return callback


def limit_options(*names: str) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Decorator adding the limit options ``names`` (of ``max_candidates``, ``max_memory``, ``max_grid``).

    Parameters
    ----------
    *names : str
        Which limits the command can raise.

    Returns
    -------
    callable
        The decorator (the options are not passed to the callback).
    """
    def decorate(command: Callable[..., Any]) -> Callable[..., Any]:
        for name in reversed(names):
            option, metavar, text = _HELP[name]
            command = click.option(option, metavar=metavar, expose_value=False, callback=_apply(name),
                                   help=text)(command)
        return command

    return decorate
