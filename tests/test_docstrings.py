"""Every public function and class carries a numpydoc docstring that documents its parameters."""

from __future__ import annotations

import inspect

import pytest

import narmax
import narmax.systems as systems

PUBLIC = [(name, getattr(narmax, name)) for name in narmax.__all__] + [
    (f"systems.{name}", getattr(systems, name)) for name in getattr(systems, "__all__", [])
]


def _documented_params(doc: str, sections: tuple[str, ...] = ("Parameters", "Other Parameters")) -> set[str]:
    lines = doc.splitlines()
    names: set[str] = set()
    inside = False
    for i, line in enumerate(lines):
        stripped = line.strip()
        if stripped in sections and i + 1 < len(lines) and set(lines[i + 1].strip()) == {"-"}:
            inside = True
            continue
        if inside and stripped and set(stripped) == {"-"}:
            continue
        if inside and stripped and not line.startswith(" " * 8) and i + 1 < len(lines) and set(
            lines[i + 1].strip()
        ) == {"-"}:
            inside = False
        if inside and stripped and ":" in stripped and not line.startswith(" " * 8):
            for part in stripped.split(":")[0].split(","):
                names.add(part.strip().lstrip("*"))
        elif inside and stripped and " " not in stripped and not line.startswith(" " * 8):
            names.add(stripped.lstrip("*"))
    return names


@pytest.mark.parametrize(("name", "obj"), PUBLIC, ids=[n for n, _ in PUBLIC])
def test_public_api_has_numpydoc(name, obj):
    if not (inspect.isclass(obj) or inspect.isfunction(obj)):
        return
    doc = inspect.getdoc(obj)
    assert doc and len(doc.splitlines()[0]) > 5, f"{name} has no docstring"
    target = obj.__init__ if inspect.isclass(obj) else obj
    if inspect.isclass(obj) and (obj.__init__ is object.__init__ or issubclass(obj, Exception)):
        return
    try:
        params = [p for p in inspect.signature(target).parameters if p not in ("self", "cls")]
    except (TypeError, ValueError):
        return
    params = [p for p in params if not p.startswith("_")]
    if not params:
        return
    # a dataclass documents its fields as parameters or as attributes
    sections = ("Parameters", "Other Parameters", "Attributes") if hasattr(obj, "__dataclass_fields__") else (
        "Parameters", "Other Parameters")
    documented = _documented_params(doc, sections)
    missing = [p for p in params if p not in documented and p not in ("args", "kwargs", "options")]
    assert not missing, f"{name}: parameters {missing} are not documented"
