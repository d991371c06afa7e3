"""Parsing of the option values the commands share: comma lists, grids, method options.

Every parser raises :class:`click.ClickException` with the option's name, which :func:`narmax.cli.main`
prints as one line ``error: …``.
"""

from __future__ import annotations

import json

import click

from ..errors import NarmaxError
from ..limits import check_grid_size

__all__ = [
    "check_execution",
    "parse_list",
    "parse_columns",
    "parse_int_grid",
    "parse_snr_grid",
    "parse_scale_grid",
    "parse_method_options",
]


def parse_list(text: str | None, option: str, *, empty: str | None = None) -> list[str]:
    """Comma-separated items of an option value (the one comma-list parser of the command line).

    Parameters
    ----------
    text : str or None
        The option value.
    option : str
        Option name for error messages.
    empty : str, optional
        The message for an empty value (default ``"OPTION is empty"``).

    Returns
    -------
    list of str
        Stripped items, in the order given.

    Raises
    ------
    click.ClickException
        If the list is empty or has an empty item.
    """
    if text is None or not text.strip():
        raise click.ClickException(empty or f"{option} is empty")
    items = [t.strip() for t in text.split(",")]
    if any(not t for t in items):
        raise click.ClickException(f"{option} {text!r} has an empty item")
    return items


def parse_columns(text: str | None, option: str) -> list[str]:
    """Column names ``NAME[,NAME...]`` of ``--input`` or ``--columns`` (a :func:`parse_list` with its own message).

    Parameters
    ----------
    text : str or None
        The value of ``--input`` or ``--columns``.
    option : str
        Which of the two, for the message.

    Returns
    -------
    list of str
        The names (a name may be a column position such as ``0``; see :func:`narmax.io.load_record`).

    Raises
    ------
    click.ClickException
        If no name is given or a name is empty.
    """
    return parse_list(text, option, empty=f"{option} names no column (expected NAME[,NAME...])")


def parse_int_grid(text: str, option: str = "--n") -> list[int]:
    """A grid of positive integers: ``10000,20000`` or ranges ``START:STOP:STEP`` (STOP included).

    Parameters
    ----------
    text : str
        The option value, e.g. ``"10000:80000:10000"`` or ``"500,1000,2000"``.
    option : str, default "--n"
        Option name for error messages.

    Returns
    -------
    list of int
        The values in the order given.

    Raises
    ------
    click.ClickException
        On an empty or malformed grid.
    narmax.limits.LimitError
        If the grid has more values than the grid limit (:mod:`narmax.limits`).
    """
    out: list[int] = []
    for item in parse_list(text, option):
        parts = item.split(":")
        try:
            nums = [int(p) for p in parts]
        except ValueError:
            raise click.ClickException(f"{option}: {item!r} is not an integer or START:STOP:STEP range") from None
        if len(nums) == 1:
            out.append(nums[0])
        elif len(nums) == 3 and nums[2] > 0 and nums[1] >= nums[0]:
            values = range(nums[0], nums[1] + 1, nums[2])
            check_grid_size(len(out) + len(values), f"{option} {text!r}")  # before the values are made
            out.extend(values)
        else:
            raise click.ClickException(
                f"{option}: {item!r} is not a START:STOP:STEP range with STEP > 0 and STOP >= START"
            )
    bad = [v for v in out if v < 1]
    if bad:
        raise click.ClickException(f"{option}: data lengths must be positive, got {bad[0]}")
    return out


def parse_snr_grid(text: str, option: str = "--snr-db") -> list[float | None]:
    """A grid of SNR values in dB; ``none`` stands for the system's stated noise level.

    Parameters
    ----------
    text : str
        The option value, e.g. ``"20,15,10,5"``.
    option : str, default "--snr-db"
        Option name for error messages.

    Returns
    -------
    list of float or None
        The values in the order given.

    Raises
    ------
    click.ClickException
        On an empty or malformed grid.
    """
    out: list[float | None] = []
    for item in parse_list(text, option):
        if item.lower() in ("none", "stated"):
            out.append(None)
            continue
        try:
            value = float(item)
        except ValueError:
            raise click.ClickException(f"{option}: {item!r} is not a number of dB (or 'none')") from None
        if value != value or value in (float("inf"), float("-inf")):
            raise click.ClickException(f"{option}: {item!r} is not a finite number of dB")
        out.append(value)
    return out


def parse_scale_grid(text: str, option: str) -> tuple[float, ...]:
    """Tanh scale factors: ``START:STOP:STEP``, a comma list or one value.

    Parameters
    ----------
    text : str
        The option value, e.g. ``"0.1:1.0:0.1"``; read by :func:`narmax.studies.scale_search.parse_scales`.
    option : str
        Option name for error messages.

    Returns
    -------
    tuple of float
        The distinct positive scales.

    Raises
    ------
    click.ClickException
        On a malformed grid.
    """
    from ..studies.scale_search import parse_scales

    try:
        return parse_scales(text)
    except NarmaxError as exc:
        raise click.ClickException(f"{option}: {exc}") from None


def check_execution(jobs: int, scheduler: str | None) -> None:
    """Refuse a bad ``--jobs`` or ``--scheduler`` before any work (and before any banner).

    Parameters
    ----------
    jobs : int
        ``--jobs``: a positive number of worker processes or -1 (one per CPU).
    scheduler : str or None
        ``--scheduler``: ``local``, ``local:N`` (N >= 1), an address or a scheduler file.

    Raises
    ------
    click.ClickException
        Naming the option.
    """
    if jobs == 0 or jobs < -1:
        raise click.ClickException(f"--jobs must be a positive integer or -1 (one per CPU), got {jobs}")
    if scheduler is None:
        return
    text = scheduler.strip()
    if not text:
        raise click.ClickException("--scheduler is empty (use local, local:N, tcp://HOST:PORT or a scheduler file)")
    if text.startswith("local:") and not (text[6:].isdigit() and int(text[6:]) >= 1):
        raise click.ClickException(f"--scheduler {scheduler!r}: local:N needs a positive number of workers N")


def parse_method_options(items: tuple[str, ...], methods: list[str]) -> dict[str, dict[str, object]]:
    """``METHOD:KEY=VALUE`` items of ``--method-option`` as ``{method: {key: value}}``.

    Parameters
    ----------
    items : tuple of str
        The option values; VALUE is read as JSON when it parses (numbers, true/false, null), else as text.
        ``all:KEY=VALUE`` applies to every method of the study.
    methods : list of str
        The study's methods.

    Returns
    -------
    dict
        Options per method.

    Raises
    ------
    click.ClickException
        On a malformed item or a method the study does not run.
    """
    out: dict[str, dict[str, object]] = {}
    for item in items:
        method, sep, rest = item.partition(":")
        key, eq, text = rest.partition("=")
        if not sep or not eq or not method.strip() or not key.strip():
            raise click.ClickException(f"--method-option {item!r} is not METHOD:KEY=VALUE")
        try:
            value: object = json.loads(text)
        except ValueError:
            value = text
        targets = methods if method.strip() == "all" else [method.strip()]
        for m in targets:
            if m not in methods:
                raise click.ClickException(f"--method-option {item!r}: the study does not run method {m!r}")
            out.setdefault(m, {})[key.strip()] = value
    return out
