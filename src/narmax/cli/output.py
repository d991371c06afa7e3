"""What the commands write besides their results: the JSON files and the warning lines."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import click

__all__ = ["write_json", "echo_warnings"]


def write_json(path: str | Path | None, payload: Any) -> None:
    """Write ``payload`` as strict JSON to ``path`` atomically (nothing without a path).

    Parameters
    ----------
    path : str, Path or None
        Destination file (the value of ``--json`` and the like).
    payload : object
        Anything :func:`narmax.io.to_jsonable` accepts.
    """
    if path:
        from ..io import atomic_write_json

        atomic_write_json(path, payload)


def echo_warnings(messages: Iterable[str]) -> None:
    """Print one line ``warning: MESSAGE`` to stderr per warning.

    Parameters
    ----------
    messages : iterable of str
        The warning messages.
    """
    for message in messages:
        click.echo(f"warning: {message}", err=True)
