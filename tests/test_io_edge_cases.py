"""CSV edge cases (issue 13, case 8): duplicate column names refused, rows with the wrong number of fields named
("row K has 2 field(s), expected 3"), one row numbering everywhere (rows from 1 below the header, plus the line of
the file)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from narmax import DataError
from narmax.cli import main
from narmax.io import load_record, read_table

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("text", ["u,u,z\n1,2,3\n4,5,6\n", '"u", u ,z\n1,2,3\n4,5,6\n', "u;u;z\n1;2;3\n4;5;6\n",
                                  "# comment\nu\tz\tu\n1\t2\t3\n4\t5\t6\n", "u z u\n1 2 3\n4 5 6\n"])
def test_duplicate_column_names_are_refused(tmp_path, text):
    path = write(tmp_path, "d.csv", text)
    with pytest.raises(DataError, match=r"two columns named 'u' \(columns \d and \d\)"):
        read_table(path)


def test_unnamed_columns_are_not_duplicates(tmp_path):
    df = read_table(write(tmp_path, "t.csv", "u,z,,\n1,2,,\n3,4,,\n"))  # trailing separators: unnamed columns
    assert list(df.columns[:2]) == ["u", "z"] and df.shape == (2, 4)


@pytest.mark.parametrize(("text", "message"), [
    ("u,y,z\n1,2,3\n4,5\n7,8,9\n", r"row 2 of '.*' \(line 3\) has 2 field\(s\), expected 3 \(the header has 3\)"),
    ("u,y,z\n1,2,3\n4,5,6\n7,8,9,10\n", r"row 3 of .* \(line 4\) has 4 field\(s\), expected 3"),
    ("u,z\n1,2,3\n4,5,6\n", r"row 1 of .* \(line 2\) has 3 field\(s\), expected 2 \(the header has 2\)"),
    ("# a\n% b\n\nu;y;z\n1;2;3\n\n4;5\n", r"row 2 of .* \(line 7\) has 2 field\(s\), expected 3"),
    ("1 2 3\n4 5 6\n7 8\n", r"row 3 of .* \(line 3\) has 2 field\(s\), expected 3 \(the first row has 3\)"),
    ('u,z\n"1,5",2\n3,4,5\n', r"row 2 of .* \(line 3\) has 3 field\(s\), expected 2"),
])
def test_rows_with_the_wrong_number_of_fields_are_named(tmp_path, text, message):
    with pytest.raises(DataError, match=message):
        read_table(write(tmp_path, "d.csv", text))


def test_one_row_numbering_with_the_line_of_the_file(tmp_path):
    path = write(tmp_path, "d.csv", "# recorded 2024\nu,z\n1,2\n\n2,3\n3,\n4,5\n")
    with pytest.raises(DataError, match=r"column 'z' .* contains NaN .* in row 3 \(line 6 of the file\)"):
        load_record(path, "u", "z")
    path = write(tmp_path, "e.csv", "u,z\n1,2\n2,x\n")
    with pytest.raises(DataError, match=r"non-numeric value 'x' in row 2 \(line 3 of the file\)"):
        load_record(path, "u", "z")
    rec = load_record(write(tmp_path, "ok.csv", "u,z\n1,2\n2,3\n3,5\n"), "u", "z")
    np.testing.assert_array_equal(rec.z, [2, 3, 5])


def test_cli_reports_the_row(tmp_path, capsys):
    bad = write(tmp_path, "d.csv", "u,y,z\n" + "".join(f"{i},{i % 3},{i % 7}\n" for i in range(30)) + "1,2\n")
    assert main(["fit", str(bad), "--input", "u", "--output", "z", "--method", "none"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: row 31 of") and "(line 32) has 2 field(s), expected 3" in err
    dup = write(tmp_path, "u.csv", "u,u,z\n" + "".join(f"{i},{i},{i % 7}\n" for i in range(30)))
    assert main(["fit", str(dup), "--input", "u", "--output", "z", "--method", "none"]) == 2
    assert "two columns named 'u'" in capsys.readouterr().err


@pytest.mark.skipif(not SHARED.is_dir(), reason="the shared real data is not at hand")
def test_real_files_still_load():
    tanks = read_table(SHARED / "cascaded_tanks" / "dataBenchmark.csv")  # a trailing separator, a sparse column
    assert list(tanks.columns[:5]) == ["uEst", "uVal", "yEst", "yVal", "Ts"] and len(tanks) == 1024
    assert load_record(tanks, "uEst", "yEst").n_samples == 1024
    with pytest.raises(DataError, match=r"column 'Ts' .* in row 2 \(line 3 of the file\)"):
        load_record(tanks, "uEst", "Ts")
    f16 = read_table(SHARED / "f16_gvt" / "f-16.txt")
    assert f16.shape == (32768, 3)
