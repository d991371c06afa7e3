"""The records a saved model is applied to (``narmax predict``, ``narmax report --data``)."""

from __future__ import annotations

from typing import Any

import click

from .data_options import DataOptions

__all__ = ["load_model", "load_records"]


def load_model(path: str) -> Any:
    """The model of a model file or a ``narmax fit --json`` file (one-line error naming the file).

    Parameters
    ----------
    path : str
        The file.

    Returns
    -------
    NarmaxModel
    """
    from ..model import NarmaxModel

    return NarmaxModel.load(path)


def load_records(model: Any, paths: tuple[str, ...], data: DataOptions, *, need_output: bool) -> list[Any]:
    """The records of ``paths`` for ``model``, checked against it before any work.

    The data options are those of ``narmax fit`` (one implementation, :mod:`narmax.cli.data_options`);
    without ``--output`` the records get a constant output at the model's operating point (free run only).

    Parameters
    ----------
    model : NarmaxModel
        The model the records are for.
    paths : tuple of str
        The data files, one record each.
    data : DataOptions
        The data options (``inputs`` and ``output`` may be None: the model's column names / no output).
    need_output : bool
        Whether the command needs the measured output (``--mode one-step``, ``--initial``).

    Returns
    -------
    list of Record

    Raises
    ------
    click.ClickException
        If the number of inputs differs from the model's, or a record is not longer than the model's
        largest lag.
    """
    import numpy as np

    from ..data import Record
    from .parsing import parse_columns

    if data.inputs is None:
        raise click.ClickException("give --input COL[,COL...]: the input column(s) of DATA, in the model's order")
    inputs = parse_columns(data.inputs, "--input")
    if len(inputs) != model.n_inputs:
        names = ", ".join(model.input_columns)
        raise click.ClickException(
            f"the model has {model.n_inputs} input(s) ({names}) but --input names {len(inputs)} column(s) "
            f"({', '.join(inputs)})")
    if need_output and data.output is None:
        raise click.ClickException("give --output COL: one-step prediction and --initial need the measured output")
    records = []
    for path in paths:
        record = data.load(path).identification[0] if data.output is not None else _inputs_only(path, inputs, data)
        if record.n_samples <= model.max_lag:
            raise click.ClickException(
                f"DATA {path!r} has {record.n_samples} row(s) after conditioning; the model reaches back "
                f"{model.max_lag} samples (its largest lag), so it needs more than {model.max_lag}")
        if data.output is None:
            record = Record(record.u, np.full(record.n_samples, model.output_offset), record.fs,
                            record.input_columns, model.output_column)
        records.append(record)
    return records


_NO_OUTPUT = "__narmax_no_output__"


def _inputs_only(path: str, inputs: list[str], data: DataOptions) -> Any:
    """The input columns of ``path`` as a record (conditioned as the data options say; its output is a dummy)."""
    from ..io import load_record, read_table
    from .parsing import parse_columns

    names = parse_columns(data.columns, "--columns") if data.columns is not None else None
    table = read_table(path, columns=names)
    table[_NO_OUTPUT] = 0.0  # the loader wants an output column; the caller replaces it
    return load_record(table, inputs, _NO_OUTPUT, decimate=data.decimate, remove_mean=data.remove_mean)
