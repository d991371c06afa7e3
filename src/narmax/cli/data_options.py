"""The data options of ``narmax fit`` and ``narmax scale-search`` and the loading of their records.

``--input/--output/--columns`` select the columns, ``--validation`` or ``--split`` give the validation
record(s), ``--decimate/--remove-mean`` condition every record (each file on its own).
:func:`data_options` adds the options to a command; the command receives them as one :class:`DataOptions`
argument ``data`` and loads its records with :meth:`DataOptions.load`.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple

import click

from .parsing import parse_columns

if TYPE_CHECKING:
    from ..data import Record

__all__ = ["DataOptions", "LoadedData", "data_options"]

_NAMES = ("inputs", "output", "columns", "validation", "validation_inputs", "validation_output", "split", "decimate",
          "remove_mean")


class LoadedData(NamedTuple):
    """The records named by the data options."""

    #: The identification records, one per DATA file (its first N samples with --split N).
    identification: list[Record]
    #: The validation records (one per --validation file, or the part of each DATA file after --split N;
    #: None without --validation and --split).
    validation: list[Record] | None
    #: First sample of the validation records in the identification files (the --split value), else 0.
    offset: int
    #: What was read, for the result JSON (:meth:`DataOptions.provenance`).
    files: tuple[str, ...] = ()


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
    validation : tuple of str, default ()
        ``--validation``: the validation data file(s) (several only where the command allows them).
    validation_inputs : str, optional
        ``--validation-input``: the input column(s) of the validation files (default ``inputs``).
    validation_output : str, optional
        ``--validation-output``: the output column of the validation files (default ``output``).
    split : int, optional
        ``--split``: identify on the first ``split`` samples of every data file, validate on the rest of each.
    decimate : int, default 1
        ``--decimate``: anti-aliased decimation factor.
    remove_mean : bool, default False
        ``--remove-mean``: remove the column means (of each file).
    validation_required : bool, default False
        Whether the command needs a validation record (``--validation`` or ``--split``).
    """

    inputs: str | None
    output: str | None
    columns: str | None = None
    validation: tuple[str, ...] = ()
    validation_inputs: str | None = None
    validation_output: str | None = None
    split: int | None = None
    decimate: int = 1
    remove_mean: bool = False
    validation_required: bool = False

    def check(self, paths: Sequence[str] = ()) -> None:
        """Check the options (and that no data file is named twice) without reading a file.

        Parameters
        ----------
        paths : sequence of str, optional
            The identification data files of the call.

        Raises
        ------
        click.ClickException
            If both or (when required) neither of ``--validation`` and ``--split`` are given, a column
            list is empty or has an empty name, or a data file is given twice.
        """
        if self.validation and self.split is not None:
            raise click.ClickException("give either --validation or --split, not both")
        if self.validation_required and not self.validation and self.split is None:
            raise click.ClickException("give --validation VAL or --split N (cross-validation data is required)")
        parse_columns(self.inputs, "--input")
        if (self.validation_inputs is not None or self.validation_output is not None) and not self.validation:
            raise click.ClickException("--validation-input and --validation-output name columns of the --validation "
                                       "file(s); give --validation VAL")
        if self.validation_inputs is not None:
            n_in = len(parse_columns(self.validation_inputs, "--validation-input"))
            if self.inputs is not None and n_in != len(parse_columns(self.inputs, "--input")):
                raise click.ClickException(f"--validation-input names {n_in} column(s); --input names "
                                           f"{len(parse_columns(self.inputs, '--input'))}")
        if self.columns is not None:
            parse_columns(self.columns, "--columns")
        for group, what in ((tuple(paths), "DATA"), (self.validation, "--validation")):
            for i, a in enumerate(group):
                for b in group[i + 1:]:
                    if _same_file(a, b):
                        raise click.ClickException(
                            f"{what} {b!r} names the same file as {a!r}: give every record once")

    def inputs_map(self, paths: Sequence[str]) -> dict[str, str]:
        """The files the call reads, keyed by how messages name them (for :class:`~narmax.cli.output.Outputs`).

        Parameters
        ----------
        paths : sequence of str
            The identification data files.

        Returns
        -------
        dict
            ``{"DATA": a, "DATA 2": b, ..., "--validation": v, "--validation 2": w, ...}``.
        """
        out: dict[str, str] = {}
        for name, group in (("DATA", tuple(paths)), ("--validation", self.validation)):
            for i, p in enumerate(group):
                out[name if i == 0 else f"{name} {i + 1}"] = p
        return out

    def _names(self, loaded: LoadedData) -> tuple[list[str], list[str]]:
        """How messages name each identification and validation record."""
        files = loaded.files[: len(loaded.identification)]
        if len(files) == 1:
            ident = ["the identification data"]
        else:
            ident = [f"DATA {f!r}" for f in files]
        if self.validation:
            valid = [f"--validation {f!r}" for f in self.validation]
        elif len(files) == 1:
            valid = [f"the part after --split {self.split}"]
        else:
            valid = [f"the part of {f!r} after --split {self.split}" for f in files]
        return ident, valid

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
        ident_names, valid_names = self._names(loaded)
        pairs = list(zip(loaded.identification, ident_names, strict=True))
        if loaded.validation is not None:
            pairs += list(zip(loaded.validation, valid_names, strict=True))
        for record, where in pairs:
            if record.n_samples <= max_lag:
                raise click.ClickException(
                    f"{where} has {record.n_samples} sample(s); {why} reach back {max_lag} samples, so it needs "
                    f"more than {max_lag}"
                )

    def load(self, paths: str | Sequence[str], *, fs: float | None = None) -> LoadedData:
        """Load the identification records from ``paths`` and the validation records the options name.

        Parameters
        ----------
        paths : str or sequence of str
            The identification data file(s) (CSV, MAT or Parquet), one record each.
        fs : float, optional
            Sampling rate of the files in Hz (before decimation).

        Returns
        -------
        LoadedData
            Identification records, validation records (or None), the split offset and the files read.

        Raises
        ------
        click.ClickException
            As :meth:`check`, or if ``--split`` leaves no validation samples in a file.
        narmax.DataError
            If a file cannot be read, a column is missing or bad (the message names the file), or the files'
            sampling rates differ.
        """
        from ..io import load_records, split_record

        files = (paths,) if isinstance(paths, str) else tuple(paths)
        self.check(files)
        inputs = parse_columns(self.inputs, "--input")
        names = parse_columns(self.columns, "--columns") if self.columns is not None else None
        kw: dict[str, Any] = {"decimate": self.decimate, "remove_mean": self.remove_mean, "columns": names, "fs": fs}
        if self.validation_inputs is None and self.validation_output is None:
            records = load_records(list(files + self.validation), inputs, self.output, **kw)
            ident, valid = records[: len(files)], records[len(files):]
        else:  # the validation files' own columns (e.g. other columns of the same file)
            v_inputs = inputs if self.validation_inputs is None else parse_columns(self.validation_inputs,
                                                                                   "--validation-input")
            v_output = self.output if self.validation_output is None else self.validation_output
            ident = load_records(list(files), inputs, self.output, **kw)
            valid = load_records(list(self.validation), v_inputs, v_output, **kw)
        if self.split is not None:
            ident, valid = [], []
            for path, record in zip(files, records, strict=True):
                if self.split >= record.n_samples:
                    raise click.ClickException(f"--split {self.split} leaves no validation samples ({path} has "
                                               f"{record.n_samples} samples after decimation)")
                a, b = split_record(record, self.split)
                ident.append(a)
                valid.append(b)
            return LoadedData(ident, valid, self.split, files)
        return LoadedData(ident, valid or None, 0, files + self.validation)

    def provenance(self, loaded: LoadedData) -> dict[str, Any]:
        """The ``data`` entry of the result JSON: every file read and which samples of it were used.

        Parameters
        ----------
        loaded : LoadedData
            The records of :meth:`load`.

        Returns
        -------
        dict
            ``files`` (identification files), ``validation_files``, ``split``, ``columns``, ``decimate``,
            ``remove_mean`` and ``records``: one entry per record with ``file``, ``role``
            (``"identification"`` or ``"validation"``), ``start`` (first sample in the file, after decimation)
            and ``n_samples``.
        """
        n_id = len(loaded.identification)
        ident_files = list(loaded.files[:n_id])
        entries = [{"file": f, "role": "identification", "start": 0, "n_samples": r.n_samples}
                   for f, r in zip(ident_files, loaded.identification, strict=True)]
        if loaded.validation is not None:
            valid_files = list(self.validation) if self.validation else ident_files
            entries += [{"file": f, "role": "validation", "start": loaded.offset, "n_samples": r.n_samples}
                        for f, r in zip(valid_files, loaded.validation, strict=True)]
        return {
            "files": ident_files,
            "validation_files": list(self.validation),
            "split": self.split,
            "columns": parse_columns(self.columns, "--columns") if self.columns is not None else None,
            "decimate": self.decimate,
            "remove_mean": self.remove_mean,
            "records": entries,
        }


def _same_file(a: str, b: str) -> bool:
    """Whether two paths name one file (after resolving links; by device and inode where both exist)."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.abspath(a) == os.path.abspath(b)


def data_options(
    *, validation_required: bool = False, several: bool = False, columns_required: bool = True,
    validation: bool = True,
) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Decorator adding the data options to a click command; the callback gets them as ``data``.

    Parameters
    ----------
    validation_required : bool, default False
        Whether the command needs ``--validation`` or ``--split``.
    several : bool, default False
        Whether ``--validation`` may be given several times (one record each; the command takes several
        DATA files too).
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
    # (option, whether it belongs to the validation group that ``validation=False`` drops)
    tagged = [
        (click.option("--input", "inputs", required=columns_required, metavar="COL[,COL...]",
                      help="Input column(s), comma separated, in the order u1, u2, ..."), False),
        (click.option("--output", "output", required=columns_required, metavar="COL", help="Output column."), False),
        (click.option("--columns", metavar="NAME[,NAME...]",
                      help="Names for all columns of the files (for files without a header line)."), False),
        (click.option("--validation", type=click.Path(dir_okay=False), metavar="VAL", multiple=several,
                      help=f"Validation data file (same columns{needed})"
                           + ("; repeat it for several validation records." if several else ".")), True),
        (click.option("--validation-input", "validation_inputs", metavar="COL[,COL...]",
                      help="Input column(s) of the --validation file(s), if they differ from --input (e.g. other "
                           "columns of the DATA file)."), True),
        (click.option("--validation-output", "validation_output", metavar="COL",
                      help="Output column of the --validation file(s), if it differs from --output."), True),
        (click.option("--split", type=click.IntRange(min=1), metavar="N",
                      help="Instead of --validation: identify on the first N samples (after decimation), validate "
                           "on the rest" + (" (of every DATA file)." if several else ".")), True),
        (click.option("--decimate", type=click.IntRange(min=1), default=1, show_default=True,
                      help="Anti-aliased decimation factor."), False),
        (click.option("--remove-mean/--keep-mean", default=False, show_default=True,
                      help="Remove column means first."), False),
    ]
    options = [option for option, validation_group in tagged if validation or not validation_group]

    def decorate(callback: Callable[..., Any]) -> Callable[..., Any]:
        @functools.wraps(callback)
        def with_data(*args: Any, **kwargs: Any) -> Any:
            values = {name: kwargs.pop(name, None) for name in _NAMES}
            values["decimate"] = values["decimate"] or 1
            values["remove_mean"] = bool(values["remove_mean"])
            given = values["validation"]
            values["validation"] = tuple(given) if several else ((given,) if given else ())
            return callback(*args, data=DataOptions(**values, validation_required=validation_required), **kwargs)

        for option in reversed(options):
            with_data = option(with_data)
        return with_data

    return decorate
