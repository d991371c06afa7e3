"""The command-line package: lazy subcommands, no click outside ``narmax.cli``, shared options and parsers."""

from __future__ import annotations

import ast
import importlib
import json
import subprocess
import sys
from pathlib import Path

import click
import numpy as np
import pandas as pd
import pytest

import narmax
from narmax.cli import COMMANDS, cli, main
from narmax.cli.methods import BUILTIN_METHODS
from narmax.cli.parsing import parse_columns, parse_list

SRC = Path(narmax.__file__).parent
HEAVY = ("scipy.stats", "pandas", "matplotlib", "numba")


def loaded_by(args: list[str]) -> tuple[int, str, list[str]]:
    """Run ``main(args)`` in a fresh interpreter: exit code, stdout, and the heavy modules it imported."""
    script = (
        "import contextlib, io, sys\n"
        "from narmax.cli import main\n"
        "buf = io.StringIO()\n"
        "with contextlib.redirect_stdout(buf):\n"
        f"    code = main({args!r})\n"
        f"print(code, ','.join(m for m in {HEAVY!r} if m in sys.modules) or '-')\n"
        "print(buf.getvalue(), end='')\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    first, _, out = done.stdout.partition("\n")
    code, loaded = first.split(" ")
    return int(code), out, [] if loaded == "-" else loaded.split(",")


@pytest.mark.parametrize("args", [["--help"], ["fit", "--help"], ["candidates", "--help"], ["demo", "--help"],
                                  ["simulate", "aeroelastic", "--help"], ["montecarlo", "--help"],
                                  ["scale-search", "--help"], ["--version"]])
def test_help_imports_no_heavy_module(args):
    code, out, loaded = loaded_by(args)
    assert code == 0 and out
    assert loaded == [], f"narmax {' '.join(args)} imported {loaded}"


def test_running_a_command_imports_what_it_needs(tmp_path):
    # the control of the test above: loaded_by sees the imports of a command that does work
    code, _, loaded = loaded_by(["simulate", "aeroelastic", "--n", "300", "--out", str(tmp_path / "s.csv")])
    assert code == 0 and "pandas" in loaded


def test_list_methods_asks_the_registry():
    code, out, _ = loaded_by(["fit", "--list-methods"])
    assert code == 0 and out.split() == narmax.method_names()


def test_help_names_every_registered_method():
    assert sorted(BUILTIN_METHODS) == narmax.method_names()
    for command in ("fit", "scale-search", "demo", "montecarlo"):
        code, text, _ = loaded_by([command, "--help"])
        flat = " ".join(text.split())
        assert code == 0 and all(f" {m}," in flat or f" {m} " in flat for m in BUILTIN_METHODS), (command, flat)


def test_montecarlo_default_methods_is_the_study_default():
    from narmax.cli.montecarlo import DEFAULT_METHODS_TEXT
    from narmax.studies.montecarlo import DEFAULT_METHODS

    assert DEFAULT_METHODS_TEXT == ",".join(DEFAULT_METHODS)


def test_command_table_matches_the_commands():
    modules = {p.stem for p in (SRC / "cli").glob("*.py")}
    for name, (module, attribute, short) in COMMANDS.items():
        command = getattr(importlib.import_module(module), attribute)
        assert isinstance(command, click.Command) and command.name == name
        assert short == " ".join(command.help.partition("\n\n")[0].split()), name
        assert click.Command(name, help=short).get_short_help_str(200) == command.get_short_help_str(200)
        modules.discard(module.rsplit(".", 1)[1])
    # every remaining module is shared code, not a command the table forgot
    assert modules == {"__init__", "__main__", "data_options", "limits", "methods", "model_data", "output", "parsing"}
    ctx = click.Context(cli)
    assert cli.list_commands(ctx) == sorted(COMMANDS)
    assert cli.get_command(ctx, "fit").name == "fit" and cli.get_command(ctx, "nope") is None


def test_lazy_help_lists_the_same_commands_as_an_eager_group():
    eager = click.Group("narmax")
    for name, (module, attribute, _) in COMMANDS.items():
        eager.add_command(getattr(importlib.import_module(module), attribute), name)
    sections = []
    for group in (cli, eager):
        with click.Context(group, info_name="narmax", terminal_width=100) as ctx:
            sections.append(group.get_help(ctx).partition("Commands:")[2])
    assert sections[0] == sections[1] and "scale-search  Scaled-tanh" in sections[0]


def test_no_click_outside_the_cli_package():
    def imports_click(path: Path) -> bool:
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import) and any(a.name.split(".")[0] == "click" for a in node.names):
                return True
            if isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").split(".")[0] == "click":
                return True
        return False

    offenders = [str(p.relative_to(SRC)) for p in SRC.rglob("*.py") if "cli" not in p.relative_to(SRC).parts
                 and imports_click(p)]
    assert offenders == []
    assert imports_click(SRC / "cli" / "fit.py")  # the control: the scan finds click where it is


def test_python_dash_m_runs_the_cli():
    done = subprocess.run([sys.executable, "-m", "narmax.cli", "--version"], capture_output=True, text=True)
    assert done.returncode == 0 and done.stdout.strip() == f"narmax, version {narmax.__version__}"


def test_parse_list():
    assert parse_list(" a, b ,c", "--x") == ["a", "b", "c"]
    for text, message in ((None, "--x is empty"), ("  ", "--x is empty"), ("a,,b", "--x 'a,,b' has an empty item"),
                          ("a,", "has an empty item")):
        with pytest.raises(click.ClickException, match=message):
            parse_list(text, "--x")
    with pytest.raises(click.ClickException, match=r"--input names no column \(expected NAME"):
        parse_columns("", "--input")


@pytest.fixture
def csv(tmp_path):
    rng = np.random.default_rng(3)
    u = rng.standard_normal(400)
    z = np.zeros(400)
    for n in range(1, 400):
        z[n] = 0.5 * z[n - 1] + u[n - 1]
    path = tmp_path / "data.csv"
    pd.DataFrame({"u": u, "z": z}).to_csv(path, index=False)
    headerless = tmp_path / "raw.csv"
    pd.DataFrame({"u": u, "z": z}).to_csv(headerless, index=False, header=False)
    return path, headerless


@pytest.mark.parametrize(("extra", "message"), [
    (["--split", "100", "--validation", "DATA"], "give either --validation or --split, not both"),
    (["--split", "400"], "--split 400 leaves no validation samples"),
    (["--input", "u,,v"], "--input 'u,,v' has an empty item"),
    (["--input", ""], "--input names no column"),
])
def test_fit_data_option_errors(csv, capsys, extra, message):
    path, _ = csv
    args = ["fit", str(path), "--input", "u", "--output", "z", "--method", "none", "--candidates",
            "terms:z(n-1);u(n-1)", *extra]
    code = main([str(path) if a == "DATA" else a for a in args])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error: ") and message in err and len(err.strip().splitlines()) == 1, err


def test_fit_reads_a_file_without_header_with_columns(csv, tmp_path, capsys):
    path, headerless = csv
    results = []
    for data, extra in ((path, []), (headerless, ["--columns", "u,z"])):
        out = tmp_path / "fit.json"
        code = main(["fit", str(data), "--input", "u", "--output", "z", "--method", "none", "--candidates",
                     "terms:z(n-1);u(n-1)", "--split", "300", "--json", str(out), *extra])
        assert code == 0, capsys.readouterr().err
        results.append(json.loads(out.read_text()))
    assert results[0]["coefficients"] == results[1]["coefficients"]
    np.testing.assert_allclose(results[0]["coefficients"], [0.5, 1.0], atol=1e-9)
    assert results[0]["n_samples"] == 300
