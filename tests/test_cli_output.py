"""The output helper of the commands (narmax.cli.output.Outputs) and the output rules of every command (issue 13,
cases 4, 5 and the folder rule of 9): every location checked before the work, outputs written as a set (all or
none replaced), no output equal to an input or to another output, missing folders refused everywhere."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import click
import numpy as np
import pandas as pd
import pytest

from narmax.cli import main
from narmax.cli.output import Outputs
from narmax.systems.benchmarks import get_system

# --------------------------------------------------------------------------- a folder nobody may write in


def _can_create_in(folder: Path) -> bool:
    try:
        (folder / ".probe").write_text("x")
    except OSError:
        return False
    (folder / ".probe").unlink()
    return True


@pytest.fixture
def rodir(tmp_path):
    """A folder in which no file can be created (chmod for users; the immutable attribute for root)."""
    folder = tmp_path / "rodir"
    folder.mkdir()
    (folder / "old.json").write_text("old\n")
    undo = None
    if os.geteuid() != 0:
        folder.chmod(0o555)
        undo = lambda: folder.chmod(0o755)  # noqa: E731
    elif shutil.which("chattr") and subprocess.run(["chattr", "+i", str(folder)], capture_output=True).returncode == 0:
        undo = lambda: subprocess.run(["chattr", "-i", str(folder)], check=True)  # noqa: E731
    if undo is None or _can_create_in(folder):
        if undo:
            undo()
        pytest.skip("cannot make a folder unwritable here")
    yield folder
    undo()


def run(args, capsys):
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


def one_error_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    return lines[0]


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


# --------------------------------------------------------------------------- the helper


def test_check_refuses_bad_locations(tmp_path, rodir):
    (tmp_path / "adir").mkdir()
    (tmp_path / "afile").write_text("x")
    data = tmp_path / "data.csv"
    data.write_text("u,z\n1,2\n")
    (tmp_path / "link.json").symlink_to(data)
    os.link(data, tmp_path / "hard.csv")
    cases = [
        (lambda o: o.file("--json", tmp_path / "nodir" / "x.json"), "folder", "does not exist"),
        (lambda o: o.file("--json", tmp_path / "afile" / "x.json"), "afile", "is not a folder"),
        (lambda o: o.file("--json", tmp_path / "adir"), "adir", "is a folder"),
        (lambda o: o.file("--json", rodir / "x.json"), "rodir", "cannot write in folder"),
        (lambda o: o.folder("--plots", tmp_path / "afile", ["a.png"]), "afile", "is a file, not a folder"),
        (lambda o: o.folder("--plots", rodir / "p", ["a.png"]), "rodir", "cannot write in folder"),
        (lambda o: o.folder("--plots", tmp_path, ["adir"]), "adir", "is a folder"),
        (lambda o: o.store("--out", tmp_path / "nodir" / "s.db"), "nodir", "does not exist"),
        (lambda o: o.file("--plot", tmp_path / "f.xyz", suffixes=(".png",)), "f.xyz", "unsupported file type"),
        (lambda o: o.file("--json", data), "the input DATA", "choose another"),
        (lambda o: o.file("--json", tmp_path / "link.json"), "the input DATA", "choose another"),  # a symlink
        (lambda o: o.file("--json", tmp_path / "hard.csv"), "the input DATA", "choose another"),  # a hard link
        (lambda o: o.file("--json", tmp_path / "sub" / ".." / "data.csv"), "input DATA", "choose another"),
        (lambda o: (o.file("--json", tmp_path / "a.json"), o.file("--model-out", tmp_path / "." / "a.json")),
         "--json", "--model-out"),
        (lambda o: (o.folder("--out", tmp_path / "d", ["demo.json"]), o.file("--json", tmp_path / "d/demo.json")),
         "demo.json", "name the same file"),
        (lambda o: (o.store("--out", tmp_path / "s.db"), o.file("--json", tmp_path / "s.db")), "--out", "same file"),
        (lambda o: o.file("--json", ""), "--json", "empty path"),
    ]
    (tmp_path / "sub").mkdir()
    for declare, *words in cases:
        outputs = Outputs(inputs={"DATA": data, "--validation": None})
        with pytest.raises(click.ClickException) as info:
            declare(outputs)
            outputs.check()
        for word in words:
            assert word in info.value.format_message(), (words, info.value.format_message())
    assert leftovers(tmp_path) == []  # the writability probe leaves nothing behind


def test_outputs_are_written_as_a_set(tmp_path):
    old = tmp_path / "old.json"
    old.write_text("old\n")
    old.chmod(0o640)
    outputs = Outputs()
    outputs.file("--json", old)
    outputs.file("--model-out", tmp_path / "new.json")
    outputs.folder("--plots", tmp_path / "plots", ["a.txt", "b.txt"])
    outputs.file("--csv", None)  # option not given: nothing to write
    outputs.check()
    assert not (tmp_path / "plots").exists()  # nothing is created by the check
    with outputs:
        outputs.json("--json", {"x": float("nan")})
        outputs.text("--model-out", "model\n")
        outputs.text("--csv", "ignored")
        for name in ("a.txt", "b.txt"):
            outputs.stage("--plots", name).write_text(name)
        assert old.read_text() == "old\n"  # nothing replaced before the block ends
    assert json.loads(old.read_text()) == {"x": None}
    assert old.stat().st_mode & 0o777 == 0o640  # the mode of the replaced file is kept
    assert (tmp_path / "new.json").read_text() == "model\n"
    assert (tmp_path / "plots" / "b.txt").read_text() == "b.txt"
    assert leftovers(tmp_path) == [] and leftovers(tmp_path / "plots") == []


def test_an_exception_in_the_block_replaces_nothing(tmp_path):
    old = tmp_path / "old.json"
    old.write_text("old\n")
    outputs = Outputs()
    outputs.file("--json", old)
    outputs.folder("--plots", tmp_path / "plots", ["a.png"])
    outputs.check()
    with pytest.raises(ZeroDivisionError), outputs:
        outputs.text("--json", "new")
        outputs.stage("--plots", "a.png").write_text("png")
        1 / 0  # noqa: B018
    assert old.read_text() == "old\n"
    assert not (tmp_path / "plots").exists()  # the folder created for the staged figure is gone again
    assert leftovers(tmp_path) == []


def test_a_failed_replace_restores_what_was_replaced(tmp_path, monkeypatch):
    first, second, third = tmp_path / "1.json", tmp_path / "2.json", tmp_path / "3.json"
    first.write_text("old 1\n")
    third.write_text("old 3\n")
    outputs = Outputs()
    for option, path in (("--a", first), ("--b", second), ("--c", third)):
        outputs.file(option, path)
    outputs.check()
    real_replace = os.replace

    def replace(src, dst):
        if Path(dst) == third:
            raise OSError(28, "No space left on device")
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(click.ClickException) as info, outputs:
        for option in ("--a", "--b", "--c"):
            outputs.text(option, "new\n")
    message = info.value.format_message()
    assert "--c" in message and "No space left" in message and "none of the outputs was replaced" in message
    assert first.read_text() == "old 1\n" and not second.exists() and third.read_text() == "old 3\n"
    assert leftovers(tmp_path) == []


def test_misuse_is_a_programming_error(tmp_path):
    outputs = Outputs()
    outputs.file("--json", tmp_path / "a.json")
    with pytest.raises(RuntimeError, match="check"), outputs:
        pass
    outputs.check()
    with pytest.raises(RuntimeError, match="declared but not written"), outputs:
        pass
    assert not (tmp_path / "a.json").exists()


# --------------------------------------------------------------------------- the commands


@pytest.fixture
def csv(tmp_path):
    real = get_system("billings").simulate(600, None, 7)
    path = tmp_path / "data.csv"
    pd.DataFrame({"force": real.u, "accel": real.z}).to_csv(path, index=False)
    return path


FIT = ["--input", "force", "--output", "accel", "--candidates", "terms:z(n-1);u(n-2);u(n-2)^2", "--method", "none"]


def test_fit_checks_outputs_before_fitting(csv, tmp_path, capsys, monkeypatch):
    import narmax.estimator

    def no_fit(*args, **kwargs):
        raise AssertionError("the fit ran before the outputs were checked")

    monkeypatch.setattr(narmax.estimator.NarmaxRegressor, "fit", no_fit)
    for extra in (["--json", tmp_path / "nodir" / "x.json"], ["--model-out", tmp_path / "nodir" / "m.json"]):
        code, out, err = run(["fit", csv, *FIT, *extra], capsys)
        assert code == 2 and out == "" and "does not exist" in one_error_line(err)


def test_fit_replaces_no_output_when_one_cannot_be_written(csv, tmp_path, capsys, rodir):
    json_path = tmp_path / "fit.json"
    json_path.write_text("old\n")
    code, out, err = run(["fit", csv, *FIT, "--json", json_path, "--model-out", rodir / "m.json"], capsys)
    assert code == 2 and out == "" and "--model-out" in one_error_line(err)
    assert json_path.read_text() == "old\n"


def test_fit_refuses_an_output_that_is_an_input_or_another_output(csv, tmp_path, capsys):
    before = csv.read_bytes()
    val = tmp_path / "val.csv"
    shutil.copy(csv, val)
    for extra, word in ((["--json", csv], "input DATA"), (["--model-out", csv], "input DATA"),
                        (["--validation", val, "--json", val], "input --validation"),
                        (["--json", tmp_path / "x.json", "--model-out", tmp_path / "x.json"], "--model-out")):
        code, out, err = run(["fit", csv, *FIT, *extra], capsys)
        assert code == 2 and word in one_error_line(err), err
    assert csv.read_bytes() == before and not (tmp_path / "x.json").exists()


def test_simulate_replaces_no_output_when_one_cannot_be_written(tmp_path, capsys, rodir):
    data = tmp_path / "sim.csv"
    data.write_text("old\n")
    code, _, err = run(["simulate", "aeroelastic", "--n", "300", "--out", data, "--json", rodir / "t.json"], capsys)
    assert code == 2 and "--json" in one_error_line(err)
    assert data.read_text() == "old\n"
    code, _, err = run(["simulate", "aeroelastic", "--n", "300", "--out", tmp_path / "sim.xlsx"], capsys)
    assert code == 2 and "unsupported file type '.xlsx'" in one_error_line(err)


def test_scale_search_plots_in_an_unwritable_folder(csv, tmp_path, capsys, rodir):
    best = tmp_path / "best.json"
    best.write_text("old\n")
    code, out, err = run(["scale-search", csv, "--split", "400", "--input", "force", "--output", "accel",
                          "--scales", "0.5", "--nu", "2", "--nz", "2", "--ne", "0", "--method", "none",
                          "--json", best, "--plots", rodir / "p"], capsys)
    line = one_error_line(err)
    assert code == 2 and out == "" and "--plots" in line and "Errno" not in line
    assert best.read_text() == "old\n"


def test_every_command_refuses_a_missing_folder(csv, tmp_path, capsys):
    missing = tmp_path / "nodir"
    commands = [
        ["candidates", "poly:nu=1,nz=1,ne=0,degree=1", "--json", missing / "c.json"],
        ["fit", csv, *FIT, "--json", missing / "f.json"],
        ["simulate", "aeroelastic", "--n", "300", "--out", missing / "s.csv"],
        ["demo", "--n", "300", "--out", missing / "demo"],
        ["montecarlo", "--system", "poly-a", "--n", "300", "--runs", "1", "--out", missing / "s.db"],
        ["montecarlo", "--system", "poly-a", "--n", "300", "--runs", "1", "--json", missing / "s.json"],
        ["scale-search", csv, "--split", "400", "--input", "force", "--output", "accel", "--out", missing / "s.db"],
    ]
    for args in commands:
        code, out, err = run(args, capsys)
        assert code == 2 and out == "" and "does not exist (create it first)" in one_error_line(err), args
    assert not missing.exists()


def test_demo_writes_its_folder_as_a_set(tmp_path, capsys):
    folder = tmp_path / "demo"
    code, out, err = run(["demo", "--n", "400", "--n-bootstrap", "5", "--method", "ttest", "--out", folder,
                          "--json", tmp_path / "d.json"], capsys)
    assert code == 0, err
    assert sorted(p.name for p in folder.iterdir()) == ["demo.json", "fig2_io_slice.png", "validation_free_run.png"]
    payload = json.loads((folder / "demo.json").read_text())
    assert payload == json.loads((tmp_path / "d.json").read_text())
    assert payload["figures"] == [str(folder / "fig2_io_slice.png"), str(folder / "validation_free_run.png")]
    assert np.isfinite(payload["validation_fit"]["free_run_vaf"])


def test_python_warnings_reach_the_command_line_as_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    import warnings

    from narmax.cli import _one_line_warnings

    with _one_line_warnings(), warnings.catch_warnings():
        warnings.simplefilter("always")
        warnings.warn("3 of 4 Dask workers run slowly\nsecond line", UserWarning, stacklevel=1)
    assert capsys.readouterr().err == "warning: 3 of 4 Dask workers run slowly\n"
