"""The data options of ``narmax fit`` and ``narmax scale-search`` and the loading of their records.

``--input/--output/--columns`` select the columns, ``--validation`` or ``--split`` give the validation
record, ``--decimate/--remove-mean`` condition both records.  :func:`data_options` adds the options to a
command; the command receives them as one :class:`DataOptions` argument ``data`` and loads its records
with :meth:`DataOptions.load`.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple

import click

from .parsing import parse_columns

if TYPE_CHECKING:
    from ..data import Record

__all__ = ["DataOptions", "LoadedData", "data_options"]

_NAMES = ("inputs", "output", "columns", "validation", "split", "decimate", "remove_mean")


class LoadedData(NamedTuple):
    """The records named by the data options."""

    #: The identification record.
    identification: Record
    #: The validation record (None without --validation and --split).
    validation: Record | None
    #: First sample of the validation record in the identification file (the --split value), else 0.
    offset: int


@dataclass(frozen=True)
class DataOptions:
    """The values of the data options of one command call.

    Parameters
    ----------
    inputs : str or None
        ``--input``: input column(s), comma separated (None: not given, on commands where it is optional).
    output : str or None
        ``--output``: the output column (None: not given, on commands where it is optional).
    columns : str, optional
        ``--columns``: names of all columns of files without a header line.
    validation : str, optional
        ``--validation``: the validation data file.
    split : int, optional
        ``--split``: identify on the first ``split`` samples, validate on the rest.
    decimate : int, default 1
        ``--decimate``: anti-aliased decimation factor.
    remove_mean : bool, default False
        ``--remove-mean``: remove the column means.
    validation_required : bool, default False
        Whether the command needs a validation record (``--validation`` or ``--split``).
    """

    inputs: str | None
    output: str | None
    columns: str | None = None
    validation: str | None = None
    split: int | None = None
    decimate: int = 1
    remove_mean: bool = False
    validation_required: bool = False

    def check(self) -> None:
        """Check the options without reading a file.

        Raises
        ------
        click.ClickException
            If both or (when required) neither of ``--validation`` and ``--split`` are given, or a column
            list is empty or has an empty name.
        """
        if self.validation and self.split is not None:
            raise click.ClickException("give either --validation or --split, not both")
        if self.validation_required and not self.validation and self.split is None:
            raise click.ClickException("give --validation VAL or --split N (cross-validation data is required)")
        parse_columns(self.inputs, "--input")
        if self.columns is not None:
            parse_columns(self.columns, "--columns")

    def check_lengths(self, loaded: LoadedData, max_lag: int, why: str) -> None:
        """Refuse records not longer than the lags the candidates reach back (before any fit).

        Parameters
        ----------
        loaded : LoadedData
            The records of :meth:`load`.
        max_lag : int
            The largest lag of the candidate set.
        why : str
            What sets the lag, for the message (e.g. ``"the candidates"``).

        Raises
        ------
        click.ClickException
            Naming the record (DATA, --validation VAL or the part after --split N).
        """
        where = {"identification": "the identification data", "validation": (
            f"--validation {self.validation!r}" if self.validation else f"the part after --split {self.split}")}
        for key, record in (("identification", loaded.identification), ("validation", loaded.validation)):
            if record is not None and record.n_samples <= max_lag:
                raise click.ClickException(
                    f"{where[key]} has {record.n_samples} sample(s); {why} reach back {max_lag} samples, so it needs "
                    f"more than {max_lag}"
                )

    def load(self, path: str, *, fs: float | None = None) -> LoadedData:
        """Load the identification record from ``path`` and the validation record the options name.

        Parameters
        ----------
        path : str
            The identification data file (CSV, MAT or Parquet).
        fs : float, optional
            Sampling rate of the files in Hz (before decimation).

        Returns
        -------
        LoadedData
            Identification record, validation record (or None) and the split offset.

        Raises
        ------
        click.ClickException
            As :meth:`check`, or if ``--split`` leaves no validation samples.
        narmax.DataError
            If a file cannot be read or a column is missing or bad.
        """
        from ..io import load_record, split_record

        self.check()
        inputs = parse_columns(self.inputs, "--input")
        names = parse_columns(self.columns, "--columns") if self.columns is not None else None
        kw: dict[str, Any] = {"decimate": self.decimate, "remove_mean": self.remove_mean, "columns": names, "fs": fs}
        record = load_record(path, inputs, self.output, **kw)
        if self.split is not None:
            if self.split >= record.n_samples:
                raise click.ClickException(f"--split {self.split} leaves no validation samples ({path} has "
                                           f"{record.n_samples} samples after decimation)")
            ident, valid = split_record(record, self.split)
            return LoadedData(ident, valid, self.split)
        valid = load_record(self.validation, inputs, self.output, **kw) if self.validation else None
        return LoadedData(record, valid, 0)


def data_options(
    *, validation_required: bool = False, columns_required: bool = True, validation: bool = True
) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Decorator adding the data options to a click command; the callback gets them as ``data``.

    Parameters
    ----------
    validation_required : bool, default False
        Whether the command needs ``--validation`` or ``--split``.
    columns_required : bool, default True
        Whether ``--input`` and ``--output`` are required (``predict`` and ``report`` take them from the
        model when they are not given; their ``DataOptions`` fields are then None).
    validation : bool, default True
        Whether the command has ``--validation`` and ``--split`` (``predict`` and ``report`` take every
        record as it is).

    Returns
    -------
    callable
        The decorator (place it between ``@click.command`` and the callback, where the options shall
        appear in the help).
    """
    needed = "; this or --split is required" if validation_required else ""
    options = [
        click.option("--input", "inputs", required=columns_required, metavar="COL[,COL...]",
                     help="Input column(s), comma separated, in the order u1, u2, ..."),
        click.option("--output", "output", required=columns_required, metavar="COL", help="Output column."),
        click.option("--columns", metavar="NAME[,NAME...]",
                     help="Names for all columns of the files (for files without a header line)."),
        click.option("--validation", type=click.Path(dir_okay=False), metavar="VAL",
                     help=f"Validation data file (same columns{needed})."),
        click.option("--split", type=click.IntRange(min=1), metavar="N",
                     help="Instead of --validation: identify on the first N samples (after decimation), validate "
                          "on the rest."),
        click.option("--decimate", type=click.IntRange(min=1), default=1, show_default=True,
                     help="Anti-aliased decimation factor."),
        click.option("--remove-mean/--keep-mean", default=False, show_default=True,
                     help="Remove column means first."),
    ]

    if not validation:  # drop --validation and --split
        options = options[:3] + options[5:]

    def decorate(callback: Callable[..., Any]) -> Callable[..., Any]:
        @functools.wraps(callback)
        def with_data(*args: Any, **kwargs: Any) -> Any:
            values = {name: kwargs.pop(name, None) for name in _NAMES}
            values["decimate"] = values["decimate"] or 1
            values["remove_mean"] = bool(values["remove_mean"])
            return callback(*args, data=DataOptions(**values, validation_required=validation_required), **kwargs)

        for option in reversed(options):
            with_data = option(with_data)
        return with_data

    return decorate
