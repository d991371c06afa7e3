"""The code fingerprint: which narmax source a stored realization was computed with.

A realization's result depends on the code of the Monte-Carlo task and on everything it runs: the
simulated systems, the candidate set and regressors, the selection methods and the estimators below them,
the seeds, the BLAS thread limit and the JSON normalisation of the payload.  The fingerprint is the SHA-256
of the source of exactly those parts, and the parts are *derived*, not listed by file name:

1. Start from the task modules (:data:`TASK_MODULES`: the configuration, which builds every task's
   arguments and seeds, and the task that simulates and selects).
2. Follow every import of a narmax module in their source (module level and inside functions), statically.
3. Each module reached brings in its whole **part**: the top-level module or package below ``narmax/``
   (``selection/``, ``estimation/``, ``systems/``, ``regressors.py``, …) with every ``.py`` file in it, and the
   imports of all those files are followed in turn.  Below ``studies/``, which holds independent studies and
   their reports, each module is a part of its own (so the Monte-Carlo summary and reports are not included:
   a store can be re-summarised and re-reported by newer code).  The package root ``narmax/__init__.py`` only
   re-exports and is not followed.

So a module that moves, or a package that is split into new files, stays covered without anyone updating a
list; a whole package directory is covered even where its ``__init__`` loads submodules lazily by name; and a
new dependency of the selection code is covered as soon as it is imported.
"""

from __future__ import annotations

import ast
import hashlib
from collections.abc import Iterable, Iterator
from pathlib import Path

__all__ = ["TASK_MODULES", "code_fingerprint", "fingerprinted_files", "compute_fingerprint"]

#: Where the derivation starts: the modules that build and run one realization.
TASK_MODULES = ("narmax.studies.montecarlo.config", "narmax.studies.montecarlo.task")
#: Packages whose modules are parts of their own (rather than the whole package being one part).
_UMBRELLAS = ("studies",)
_PACKAGE = "narmax"


def _module_file(root: Path, name: str) -> Path | None:
    """Source file of the narmax module ``name`` below ``root`` (the ``narmax`` directory), if it exists."""
    parts = name.split(".")[1:]
    base = root.joinpath(*parts)
    if base.with_suffix(".py").is_file():
        return base.with_suffix(".py")
    if (base / "__init__.py").is_file():
        return base / "__init__.py"
    return None


def _module_name(root: Path, path: Path) -> str:
    rel = path.relative_to(root).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join([_PACKAGE, *parts])


def _import_statements(body: list[ast.stmt]) -> Iterator[ast.Import | ast.ImportFrom]:
    """Every import statement in a block, at any nesting of statements (functions, classes, if, try, with …)."""
    for node in body:
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node
            continue
        for name in ("body", "orelse", "finalbody", "handlers", "cases"):
            inner = getattr(node, name, None)
            if isinstance(inner, list):
                yield from _import_statements(inner)


def _imported_modules(root: Path, path: Path) -> set[str]:
    """Narmax modules named by the import statements of one file (absolute and relative, at any depth)."""
    name = _module_name(root, path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in _import_statements(ast.parse(path.read_bytes(), filename=str(path)).body):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
            continue
        if node.level:
            anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
            base = ".".join(anchor + ([node.module] if node.module else []))
        else:
            base = node.module or ""
        found.add(base)
        found.update(f"{base}.{alias.name}" for alias in node.names)  # `from package import submodule`
    return {m for m in found if m.split(".")[0] == _PACKAGE and m != _PACKAGE and _module_file(root, m)}


def _part(root: Path, module: str) -> list[Path]:
    """The files of the part a module belongs to (see the module notes)."""
    parts = module.split(".")[1:]
    if parts[0] in _UMBRELLAS:
        return [p for p in [_module_file(root, module)] if p is not None]
    top = root / parts[0]
    return sorted(top.rglob("*.py")) if top.is_dir() else [top.with_suffix(".py")]


def fingerprinted_files(root: str | Path | None = None, start: Iterable[str] = TASK_MODULES) -> list[str]:
    """The source files the fingerprint covers, relative to the ``narmax`` directory, sorted.

    Parameters
    ----------
    root : str or path-like, optional
        The ``narmax`` package directory (default: the one this module belongs to).
    start : iterable of str, default TASK_MODULES
        Module names the derivation starts from.

    Returns
    -------
    list of str
        POSIX paths such as ``"selection/bootstrap.py"``.
    """
    base = Path(__file__).resolve().parents[2] if root is None else Path(root)
    files: set[Path] = set()
    queue = [m for m in start if _module_file(base, m)]
    while queue:
        for f in _part(base, queue.pop()):
            if f not in files:
                files.add(f)
                queue.extend(_imported_modules(base, f))
    return sorted(f.relative_to(base).as_posix() for f in files)


def compute_fingerprint(root: str | Path | None = None) -> str:
    """SHA-256 over the path and bytes of every file of :func:`fingerprinted_files`.

    Parameters
    ----------
    root : str or path-like, optional
        The ``narmax`` package directory (default: the one this module belongs to).

    Returns
    -------
    str
        64 hexadecimal digits.
    """
    base = Path(__file__).resolve().parents[2] if root is None else Path(root)
    digest = hashlib.sha256()
    for rel in fingerprinted_files(base):
        digest.update(rel.encode())
        digest.update(b"\0")
        digest.update((base / rel).read_bytes())
        digest.update(b"\0")
    return digest.hexdigest()


def code_fingerprint() -> str:
    """SHA-256 of the source of every narmax module that determines a realization's result.

    Derived from the task's imports (see :mod:`narmax.studies.montecarlo.fingerprint`) and computed once per
    process, on first use — in practice when the study is configured, right after the import, i.e. from the
    code this process has loaded.  It is part of a study's configuration, so a store is never extended with
    different code, and every worker checks that it runs the code the study was configured with.

    Returns
    -------
    str
        64 hexadecimal digits.
    """
    global _CODE_FINGERPRINT
    if _CODE_FINGERPRINT is None:
        _CODE_FINGERPRINT = compute_fingerprint()
    return _CODE_FINGERPRINT


#: The fingerprint of this process's code (computed by the first :func:`code_fingerprint` call).
_CODE_FINGERPRINT: str | None = None
