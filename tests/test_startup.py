"""Start-up cost: ``import narmax`` and ``narmax --help`` load no heavy dependency (lazy imports)."""

from __future__ import annotations

import subprocess
import sys

import pytest

import narmax

HEAVY = ("scipy.stats", "pandas", "matplotlib", "numba")


def loaded_after(code: str) -> list[str]:
    """The heavy modules in ``sys.modules`` after running ``code`` in a fresh interpreter."""
    script = f"import sys\n{code}\nprint('loaded:' + ','.join(m for m in {HEAVY!r} if m in sys.modules))"
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    last = done.stdout.splitlines()[-1]
    assert last.startswith("loaded:"), done.stdout
    return [m for m in last.removeprefix("loaded:").split(",") if m]


def test_import_narmax_is_lazy():
    assert loaded_after("import narmax") == []
    assert loaded_after("import narmax; narmax.Term.parse('u(n-1)')") == []
    assert {"pandas", "numba"} <= set(loaded_after("import narmax, pandas, numba"))  # the control: it can fail


def test_lazy_exports_resolve_to_their_definitions():
    from narmax import estimation, estimator, selection, terms

    assert narmax.__all__ == sorted(narmax.__all__) and len(narmax.__all__) == len(set(narmax.__all__))
    for name in narmax.__all__:
        obj = getattr(narmax, name)
        assert getattr(obj, "__name__", name) == name
    assert narmax.NarmaxRegressor is estimator.NarmaxRegressor and narmax.Term is terms.Term
    assert narmax.extended_least_squares is estimation.extended_least_squares
    assert narmax.select_structure is selection.select_structure
    assert narmax.estimation is estimation  # submodules are attributes, as with eager imports
    assert set(narmax.__all__) <= set(dir(narmax))
    namespace: dict[str, object] = {}
    exec("from narmax import *", namespace)
    assert set(narmax.__all__) <= set(namespace)
    with pytest.raises(AttributeError, match="no attribute 'not_a_name'"):
        narmax.not_a_name  # noqa: B018
