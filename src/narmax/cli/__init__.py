"""The ``narmax`` command line (contract §3).

Every command exits 0 on success and, on bad input, prints one line ``error: …`` to stderr and
exits 2 — never a traceback.  Every command declares its output files to one
:class:`narmax.cli.output.Outputs`, which checks them all before the work starts and writes them as a set
(all replaced, or none); see that module for how a command uses it.  :func:`main` is the one place that
turns errors into those messages and exit codes.

Each command lives in its own module (``narmax.cli.fit`` for ``narmax fit``, …) and is imported
only when it is invoked; ``narmax --help`` lists the commands from the table below without
importing them, so it starts without SciPy, pandas, matplotlib or numba.
"""

from __future__ import annotations

import contextlib
import importlib
import signal
import sys
import threading
import warnings
from collections.abc import Iterator
from typing import Any

import click

from .._version import __version__
from ..errors import NarmaxError

__all__ = ["main", "cli", "COMMANDS", "LazyGroup", "Terminated"]

#: Command name -> (module, attribute, one-line help shown by ``narmax --help``).  The one-line help
#: is the first sentence of the command's docstring (a test keeps the two equal).
COMMANDS: dict[str, tuple[str, str, str]] = {
    "candidates": ("narmax.cli.candidates", "candidates",
                   "List the candidate set of SPEC (poly:…, additive:…, terms:…)."),
    "demo": ("narmax.cli.demo", "demo",
             "The main job: simulate the aeroelastic system, detect its structure, compare with the truth."),
    "fit": ("narmax.cli.fit", "fit",
            "Structure detection (or, with --method none, estimation of the whole candidate set) on DATA."),
    "montecarlo": ("narmax.cli.montecarlo", "montecarlo",
                   "The paper's Monte-Carlo protocol: exact/over/under rates per method, SNR and N."),
    "predict": ("narmax.cli.predict", "predict",
                "Apply a saved model (--model-out or fit --json) to new records: free run or one-step prediction."),
    "report": ("narmax.cli.report", "report",
               "Write one self-contained HTML report of a fit JSON (narmax fit --json) or a model file."),
    "scale-search": ("narmax.cli.scale_search", "scale_search",
                     "Scaled-tanh structure detection with cross-validation over a grid of scale factors."),
    "simulate": ("narmax.cli.simulate", "simulate",
                 "Simulate a system and write its data and exact NARMAX truth."),
}


class LazyGroup(click.Group):
    """A click group whose subcommands are imported when they are invoked, not when the group is built.

    Parameters
    ----------
    *args
        Positional arguments of :class:`click.Group`.
    lazy_commands : dict
        Command name -> ``(module, attribute, short help)``; the command object is
        ``getattr(importlib.import_module(module), attribute)``.
    **kwargs
        Keyword arguments of :class:`click.Group`.
    """

    def __init__(self, *args, lazy_commands: dict[str, tuple[str, str, str]], **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.lazy_commands = dict(lazy_commands)

    def list_commands(self, ctx: click.Context) -> list[str]:
        """Names of the eager and the lazy commands, sorted."""
        return sorted(set(super().list_commands(ctx)) | set(self.lazy_commands))

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        """The command ``cmd_name``, importing its module on first use (None for an unknown name)."""
        if cmd_name in self.commands or cmd_name not in self.lazy_commands:
            return super().get_command(ctx, cmd_name)
        module, attribute, _ = self.lazy_commands[cmd_name]
        command = getattr(importlib.import_module(module), attribute)
        self.add_command(command, cmd_name)
        return command

    def invoke(self, ctx: click.Context) -> Any:
        """Run the command; an interruption leaves it as :class:`_Stopped` (click would print a blank line)."""
        try:
            return super().invoke(ctx)
        except KeyboardInterrupt as exc:
            raise _Stopped() from exc

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        """The ``Commands:`` section of the help, from the table's short help texts (nothing is imported)."""
        names = self.list_commands(ctx)
        if not names:
            return
        limit = formatter.width - 6 - max(len(name) for name in names)
        rows = []
        for name in names:
            if name in self.commands:
                short = self.commands[name].get_short_help_str(limit)
            else:
                short = click.Command(name, help=self.lazy_commands[name][2]).get_short_help_str(limit)
            rows.append((name, short))
        with formatter.section("Commands"):
            formatter.write_dl(rows)


@click.group(cls=LazyGroup, lazy_commands=COMMANDS, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="narmax")
def cli() -> None:
    """NARMAX identification with structure detection (bootstrap, t-test, stepwise, FROLS)."""


class _Stopped(BaseException):
    """A command was interrupted (Ctrl-C or SIGTERM); passes click, which would turn it into Abort."""


class Terminated(KeyboardInterrupt):
    """Raised in the main thread on ``SIGTERM`` while :func:`main` runs: the same clean stop as Ctrl-C."""


_TERMINATED = threading.Event()  # set by the handler: libraries may re-raise a plain KeyboardInterrupt


def _terminate(signum: int, frame: object) -> None:
    _TERMINATED.set()
    raise Terminated()


@contextlib.contextmanager
def _sigterm_interrupts() -> Iterator[None]:
    """Turn ``SIGTERM`` into :class:`Terminated` (so worker processes are stopped as on Ctrl-C)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _TERMINATED.clear()
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def _one_line_warnings() -> Iterator[None]:
    """Print every Python warning that reaches the command line as one line ``warning: MESSAGE``."""
    previous = warnings.showwarning

    def show(message: Warning | str, category: type[Warning], *args: Any, **kwargs: Any) -> None:
        click.echo(f"warning: {str(message).strip().splitlines()[0] if str(message).strip() else category.__name__}",
                   err=True)

    warnings.showwarning = show
    try:
        yield
    finally:
        warnings.showwarning = previous


def _message(exc: BaseException) -> str:
    """The text of an error for the ``error:`` line; never empty."""
    if isinstance(exc, MemoryError):
        detail = str(exc).strip()
        return "out of memory" + (f" ({detail})" if detail else "") + "; ask for less (see docs/interface.md, limits)"
    if isinstance(exc, OSError) and exc.strerror:
        where = f" {exc.filename!r}" if exc.filename else ""
        return f"{exc.strerror}{where}"
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def main(argv: list[str] | None = None) -> int:
    """Run the command line and return its exit status.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after ``narmax`` (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        0 on success; 2 on bad input, a failed computation or a file that cannot be written (after one line
        ``error: …`` on stderr); 130 when interrupted (Ctrl-C), 143 when terminated (``SIGTERM``).
    """
    try:
        with _sigterm_interrupts(), _one_line_warnings():
            cli.main(args=argv, prog_name="narmax", standalone_mode=False)
    except click.exceptions.Exit as exc:
        return int(exc.exit_code)
    except click.ClickException as exc:
        click.echo(f"error: {exc.format_message() or type(exc).__name__}", err=True)
        return 2
    except (click.exceptions.Abort, KeyboardInterrupt, _Stopped):
        kept = "no output file was written; a --out store keeps the finished work"
        if _TERMINATED.is_set():
            click.echo(f"error: terminated by SIGTERM ({kept})", err=True)
            return 143
        click.echo(f"error: interrupted ({kept})", err=True)
        return 130
    except (NarmaxError, OSError, MemoryError) as exc:
        click.echo(f"error: {_message(exc)}", err=True)
        return 2
    except Exception as exc:
        if not _numerical(exc):
            raise
        # a numerical failure the library did not turn into a NarmaxError: one line, not a traceback
        click.echo(f"error: numerical failure ({type(exc).__name__}: {_message(exc)})", err=True)
        return 2
    return 0


def _numerical(exc: BaseException) -> bool:
    """True for NumPy's LinAlgError and floating-point errors (without importing NumPy at start-up)."""
    np = sys.modules.get("numpy")
    return isinstance(exc, FloatingPointError) or (np is not None and isinstance(exc, np.linalg.LinAlgError))
