"""What the commands write: their output files (checked before any work, written as a set) and warning lines.

Every command writes its files through one :class:`Outputs` object, in three steps::

    from .output import Outputs

    outputs = Outputs(inputs={"DATA": path, "--validation": validation})  # files the command reads
    outputs.file("--json", json_path)                  # declare every output (None: option not given)
    outputs.file("--model-out", model_out)
    outputs.folder("--plots", plots_dir, ["fit.png", "residuals.png"])  # a folder and the files it gets
    outputs.check()                                    # 1. before any work: refuse bad locations
    result = ...                                       # 2. the work (nothing is written yet)
    with outputs:                                      # 3. stage every output, then replace them all
        outputs.json("--json", result)                 #    (a no-op for an option that was not given)
        outputs.text("--model-out", model.to_json(indent=2))
        for name in ("fit.png", "residuals.png"):
            plot(..., outputs.stage("--plots", name))  #    any writer: a temporary path with the same suffix

The rules, the same for every command (docs/interface.md, "Errors and output files"):

* :meth:`Outputs.check` refuses, with one ``error: …`` line naming the option: an output whose folder does
  not exist (folders are never created, except a folder output such as ``--plots DIR`` itself, whose parent
  must exist), that is not a folder or not writable, an output that is an existing folder (or, for a folder
  output, an existing file), an unsupported suffix, and any output that is the same file as an input or as
  another output (paths are compared after resolving symbolic links, and by device and inode when both
  exist).
* Inside ``with outputs:`` each output goes to a temporary file in its destination's folder.  When the
  block ends without an exception, the existing destinations are backed up (hard links) and every
  temporary file is moved over its destination with :func:`os.replace`; if one move fails, the
  destinations already replaced are restored, so either all outputs are replaced or none is.  If the block
  raises, the temporary files are removed and no destination is touched.  Every declared output must be
  staged in the block.
* A result store (:meth:`Outputs.store`, ``--out`` of ``montecarlo``/``scale-search``) is updated in place
  by the command itself; it is checked like the other outputs but not staged.

Only a ``kill -9`` during the final renames (microseconds) can leave some outputs replaced and others not;
each file is then still complete, old or new.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import click

__all__ = ["Outputs", "figure_suffixes", "echo_warnings"]

_FILE, _FOLDER, _STORE = "file", "folder", "store"


def echo_warnings(messages: Iterable[str]) -> None:
    """Print one line ``warning: MESSAGE`` to stderr per warning.

    Parameters
    ----------
    messages : iterable of str
        The warning messages.
    """
    for message in messages:
        click.echo(f"warning: {message}", err=True)


def figure_suffixes() -> tuple[str, ...]:
    """The file suffixes matplotlib can write (``.png``, ``.pdf``, ``.svg``, …), for :meth:`Outputs.file`.

    Returns
    -------
    tuple of str
        The suffixes with their dot, sorted.
    """
    from matplotlib.backend_bases import FigureCanvasBase

    return tuple(sorted(f".{k}" for k in FigureCanvasBase.get_supported_filetypes()))


def _umask() -> int:
    from ..io.atomic import _umask as umask

    return umask()


def _real(path: Path) -> str:
    return os.path.normcase(os.path.realpath(os.path.abspath(path)))


def _same_file(a: Path, b: Path) -> bool:
    if _real(a) == _real(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc) or type(exc).__name__


@dataclass
class _Entry:
    option: str
    kind: str
    path: Path
    names: tuple[str, ...] = ()
    suffixes: tuple[str, ...] | None = None
    staged: dict[str, Path] = field(default_factory=dict)  # name ("" for a file) -> temporary file
    created_folder: bool = False

    def destinations(self) -> dict[str, Path]:
        if self.kind == _FOLDER:
            return {name: self.path / name for name in self.names}
        return {"": self.path}

    def label(self, name: str = "") -> str:
        shown = str(self.path / name) if name else str(self.path)
        return f"{self.option} {shown!r}"


class Outputs:
    """The output files of one command call: declared and checked before the work, written as a set.

    See the module docstring for how a command uses it.

    Parameters
    ----------
    inputs : mapping of str to path, optional
        The files the command reads, keyed by how the user names them (``"DATA"``, ``"--validation"``);
        ``None`` values are ignored.  No output may be one of them.
    """

    def __init__(self, inputs: Mapping[str, str | os.PathLike[str] | None] | None = None) -> None:
        self._inputs = {k: Path(v) for k, v in (inputs or {}).items() if v is not None and str(v) != ""}
        self._entries: dict[str, _Entry] = {}
        self._checked = False
        self._open = False

    # -- declaring ----------------------------------------------------------------------------------------

    def _declare(self, entry: _Entry) -> Path:
        if self._checked:
            raise RuntimeError("declare every output before Outputs.check()")
        if entry.option in self._entries:
            raise RuntimeError(f"output {entry.option} declared twice")
        self._entries[entry.option] = entry
        return entry.path

    @staticmethod
    def _path(option: str, path: str | os.PathLike[str]) -> Path:
        if not str(path).strip():
            raise click.ClickException(f"{option} names no file (empty path)")
        return Path(path)

    def file(
        self, option: str, path: str | os.PathLike[str] | None, *, suffixes: Sequence[str] | None = None
    ) -> Path | None:
        """Declare an output file.

        Parameters
        ----------
        option : str
            The option that names it (``"--json"``), for messages; one declaration per option.
        path : str, path-like or None
            The option's value; ``None`` (option not given) declares nothing.
        suffixes : sequence of str, optional
            The allowed suffixes (lower case, with the dot), e.g. ``(".csv", ".parquet")``.

        Returns
        -------
        Path or None
            The path, or None.
        """
        if path is None:
            return None
        allowed = None if suffixes is None else tuple(s.lower() for s in suffixes)
        return self._declare(_Entry(option, _FILE, self._path(option, path), suffixes=allowed))

    def folder(self, option: str, path: str | os.PathLike[str] | None, names: Iterable[str]) -> Path | None:
        """Declare an output folder and the files the command writes into it.

        The folder is created when the outputs are written if it does not exist (its parent must); other
        files in it are left alone.

        Parameters
        ----------
        option : str
            The option that names it (``"--plots"``).
        path : str, path-like or None
            The option's value; ``None`` declares nothing.
        names : iterable of str
            The file names the command writes into the folder (each must be staged).

        Returns
        -------
        Path or None
            The folder, or None.
        """
        if path is None:
            return None
        listed = tuple(names)
        for name in listed:
            if not name or Path(name).name != name:
                raise RuntimeError(f"folder output {option}: {name!r} is not a plain file name")
        return self._declare(_Entry(option, _FOLDER, self._path(option, path), names=listed))

    def store(self, option: str, path: str | os.PathLike[str] | None) -> Path | None:
        """Declare a file the command opens and updates itself (a result store): checked, not staged.

        Parameters
        ----------
        option : str
            The option that names it (``"--out"``).
        path : str, path-like or None
            The option's value; ``None`` declares nothing.

        Returns
        -------
        Path or None
            The path, or None.
        """
        if path is None:
            return None
        return self._declare(_Entry(option, _STORE, self._path(option, path)))

    # -- checking -----------------------------------------------------------------------------------------

    def check(self) -> None:
        """Check every declared output location; call it before any work.

        Raises
        ------
        click.ClickException
            Naming the option and the problem (see the module docstring for the rules).
        """
        self._check_conflicts()
        probed: dict[str, str | None] = {}
        for entry in self._entries.values():
            self._check_entry(entry, probed)
        self._checked = True

    def _check_entry(self, entry: _Entry, probed: dict[str, str | None]) -> None:
        p = entry.path
        where = entry.label()
        if entry.kind == _FOLDER:
            if p.exists() and not p.is_dir():
                raise click.ClickException(f"{where} is a file, not a folder")
        elif p.is_dir():
            raise click.ClickException(f"{where} is a folder; give a file name")
        if entry.suffixes is not None and p.suffix.lower() not in entry.suffixes:
            raise click.ClickException(
                f"{where}: unsupported file type {p.suffix or '(no suffix)'!r} (use {', '.join(entry.suffixes)})"
            )
        parent = p.parent if str(p.parent) else Path(".")
        if not parent.exists():
            raise click.ClickException(f"{where}: folder {str(parent)!r} does not exist (create it first)")
        if not parent.is_dir():
            raise click.ClickException(f"{where}: {str(parent)!r} is not a folder")
        target = p if entry.kind == _FOLDER and p.is_dir() else parent
        if entry.kind == _FOLDER and p.is_dir():
            for name in entry.names:
                if (p / name).is_dir():
                    raise click.ClickException(f"{entry.label(name)} is a folder; it cannot be replaced by a file")
        problem = self._probe(target, probed)
        if problem is not None:
            raise click.ClickException(f"{where}: cannot write in folder {str(target)!r} ({problem})")

    @staticmethod
    def _probe(folder: Path, probed: dict[str, str | None]) -> str | None:
        """None if a file can be created in ``folder`` (tried for real: permissions, read-only mounts)."""
        key = _real(folder)
        if key not in probed:
            try:
                fd, name = tempfile.mkstemp(dir=folder, prefix=".narmax-probe-", suffix=".tmp")
            except OSError as exc:
                probed[key] = _reason(exc)
            else:
                os.close(fd)
                with contextlib.suppress(OSError):
                    os.unlink(name)
                probed[key] = None
        return probed[key]

    def _check_conflicts(self) -> None:
        files: list[tuple[str, Path]] = []
        for entry in self._entries.values():
            for name, dest in entry.destinations().items():
                files.append((entry.label(name), dest))
        for label, dest in files:
            for input_name, src in self._inputs.items():
                if _same_file(dest, src):
                    raise click.ClickException(
                        f"{label} is the input {input_name} {str(src)!r}; choose another output path"
                    )
        for i, (label_a, a) in enumerate(files):
            for label_b, b in files[i + 1 :]:
                if _same_file(a, b):
                    raise click.ClickException(f"{label_a} and {label_b} name the same file; give different paths")

    # -- writing ------------------------------------------------------------------------------------------

    def __enter__(self) -> Outputs:
        if not self._checked:
            raise RuntimeError("call Outputs.check() before the work, and before writing")
        if self._open:
            raise RuntimeError("the outputs are already being written")
        self._open = True
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        self._open = False
        if exc_type is not None:
            self.discard()
            return
        self.commit()

    def _entry(self, option: str, name: str | None) -> _Entry | None:
        if not self._open:
            raise RuntimeError("stage outputs inside 'with outputs:'")
        entry = self._entries.get(option)
        if entry is None:
            return None
        if entry.kind == _STORE:
            raise RuntimeError(f"{option} is a store; the command writes it itself")
        if entry.kind == _FOLDER and name not in entry.names:
            raise RuntimeError(f"{name!r} is not a declared file of folder output {option}")
        if entry.kind == _FILE and name is not None:
            raise RuntimeError(f"{option} is a file output; it takes no file name")
        return entry

    def given(self, option: str) -> bool:
        """Whether ``option`` was declared with a path (the user gave it).

        Parameters
        ----------
        option : str
            The option.

        Returns
        -------
        bool
            True if declared.
        """
        return option in self._entries

    def destination(self, option: str, name: str | None = None) -> Path | None:
        """The final path of an output (None if the option was not given).

        Parameters
        ----------
        option : str
            The option.
        name : str, optional
            The file name inside a folder output.

        Returns
        -------
        Path or None
            The destination.
        """
        entry = self._entries.get(option)
        if entry is None:
            return None
        return entry.path / name if entry.kind == _FOLDER and name else entry.path

    def stage(self, option: str, name: str | None = None) -> Path | None:
        """A temporary file (same folder, same suffix) to write the output ``option`` to.

        Parameters
        ----------
        option : str
            The declared option.
        name : str, optional
            For a folder output: which of its declared files.

        Returns
        -------
        Path or None
            The temporary file (it exists, empty), or None if the option was not given.  Write the output
            there by any means (e.g. ``figure.savefig(path)``); it replaces the destination when the
            ``with`` block ends.

        Raises
        ------
        click.ClickException
            If the temporary file cannot be created.
        """
        entry = self._entry(option, name)
        if entry is None:
            return None
        key = name or ""
        if key in entry.staged:
            raise RuntimeError(f"{entry.label(key)} staged twice")
        dest = entry.path / key if entry.kind == _FOLDER else entry.path
        if entry.kind == _FOLDER and not entry.path.is_dir():
            try:
                entry.path.mkdir()
            except FileExistsError:
                pass
            except OSError as exc:
                raise click.ClickException(f"cannot create folder {entry.label()}: {_reason(exc)}") from None
            else:
                entry.created_folder = True
        directory = dest.parent if str(dest.parent) else Path(".")
        try:
            fd, tmp = tempfile.mkstemp(dir=directory, prefix=f".{dest.name}.", suffix=f".tmp{dest.suffix}")
        except OSError as exc:
            raise click.ClickException(f"cannot write {entry.label(key)}: {_reason(exc)}") from None
        os.close(fd)
        entry.staged[key] = Path(tmp)
        return Path(tmp)

    def text(self, option: str, text: str, name: str | None = None) -> None:
        """Stage a text output (UTF-8); a no-op if the option was not given.

        Parameters
        ----------
        option : str
            The declared option.
        text : str
            The complete contents.
        name : str, optional
            For a folder output: which of its files.
        """
        tmp = self.stage(option, name)
        if tmp is not None:
            try:
                tmp.write_text(text, encoding="utf-8")
            except OSError as exc:
                raise click.ClickException(f"cannot write {option}: {_reason(exc)}") from None

    def json(self, option: str, payload: Any, name: str | None = None) -> None:
        """Stage a strict-JSON output (NaN and infinities become ``null``); a no-op if the option was not given.

        Parameters
        ----------
        option : str
            The declared option.
        payload : object
            Anything :func:`narmax.io.to_jsonable` accepts.
        name : str, optional
            For a folder output: which of its files.
        """
        if option not in self._entries:
            self._entry(option, name)  # still refuse misuse outside the block
            return
        from ..io import to_jsonable

        text = json.dumps(to_jsonable(payload, allow_nan=False), indent=2, allow_nan=False, ensure_ascii=False)
        self.text(option, text + "\n", name)

    def _staged_pairs(self) -> list[tuple[_Entry, str, Path, Path]]:
        pairs = []
        for entry in self._entries.values():
            if entry.kind == _STORE:
                continue
            for name, dest in entry.destinations().items():
                tmp = entry.staged.get(name)
                if tmp is None:
                    raise RuntimeError(f"output {entry.label(name)} was declared but not written")
                pairs.append((entry, name, tmp, dest))
        return pairs

    def commit(self) -> list[Path]:
        """Replace every destination by its staged file, all or none (called at the end of ``with outputs:``).

        Returns
        -------
        list of Path
            The destinations written.

        Raises
        ------
        click.ClickException
            If a destination cannot be replaced; the ones already replaced are restored first.
        """
        try:
            pairs = self._staged_pairs()
        except BaseException:
            self.discard()
            raise
        backups: dict[Path, Path | None] = {}
        replaced: list[Path] = []
        failed = ""
        try:
            for entry, name, tmp, dest in pairs:
                failed = entry.label(name)
                with open(tmp, "rb") as f:
                    os.fsync(f.fileno())
                try:
                    mode = dest.stat().st_mode & 0o7777
                except OSError:
                    mode = 0o666 & ~_umask()
                os.chmod(tmp, mode)
                backups[dest] = self._backup(dest)
            for entry, name, tmp, dest in pairs:
                failed = entry.label(name)
                os.replace(tmp, dest)
                replaced.append(dest)
        except BaseException as exc:
            unrestored = self._restore(replaced, backups)
            self._remove([tmp for _, _, tmp, _ in pairs] + [b for b in backups.values() if b is not None])
            self._remove_created_folders()
            if not isinstance(exc, OSError):
                raise
            detail = "none of the outputs was replaced" if not unrestored else (
                "could not restore " + ", ".join(repr(str(p)) for p in unrestored))
            raise click.ClickException(f"cannot write {failed}: {_reason(exc)}; {detail}") from None
        self._remove([b for b in backups.values() if b is not None])
        for folder in {dest.parent for dest in replaced}:
            _fsync_dir(folder)
        for entry in self._entries.values():
            entry.staged.clear()
        return replaced

    @staticmethod
    def _backup(dest: Path) -> Path | None:
        """A second name for the current destination (a hard link, else a copy), or None if there is none."""
        if not os.path.lexists(dest):
            return None
        directory = dest.parent if str(dest.parent) else Path(".")
        fd, name = tempfile.mkstemp(dir=directory, prefix=f".{dest.name}.", suffix=".bak")
        os.close(fd)
        os.unlink(name)
        try:
            os.link(dest, name, follow_symlinks=False)
        except (OSError, NotImplementedError):  # no hard links here (or of symbolic links): a copy
            import shutil

            shutil.copy2(dest, name, follow_symlinks=False)
        return Path(name)

    @staticmethod
    def _restore(replaced: list[Path], backups: Mapping[Path, Path | None]) -> list[Path]:
        unrestored = []
        for dest in reversed(replaced):
            backup = backups.get(dest)
            try:
                if backup is None:
                    os.unlink(dest)
                else:
                    os.replace(backup, dest)
            except OSError:
                unrestored.append(dest)
        return unrestored

    @staticmethod
    def _remove(paths: Iterable[Path]) -> None:
        for p in paths:
            with contextlib.suppress(OSError):
                os.unlink(p)

    def _remove_created_folders(self) -> None:
        for entry in self._entries.values():
            if entry.created_folder:
                with contextlib.suppress(OSError):
                    entry.path.rmdir()  # only if empty
                entry.created_folder = False

    def discard(self) -> None:
        """Remove the staged files (and a folder output created for them); no destination is touched."""
        for entry in self._entries.values():
            self._remove(entry.staged.values())
            entry.staged.clear()
        self._remove_created_folders()


def _fsync_dir(directory: Path) -> None:
    from ..io.atomic import _fsync_dir as fsync_dir

    fsync_dir(directory if str(directory) else Path("."))
