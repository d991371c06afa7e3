"""``narmax report`` / ``fit --report``: one self-contained HTML file; what is missing is said; replicates kept."""

from __future__ import annotations

import hashlib
import json
import re
import shutil
from html.parser import HTMLParser

import numpy as np
import pandas as pd
import pytest

import narmax
from narmax.cli import main
from narmax.systems.benchmarks import get_system

CANDS = "poly:nu=2,nz=2,ne=1,degree=2,umin=1"


def run(args, capsys):
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


class Page(HTMLParser):
    """Images, external references and section ids of a page."""

    def __init__(self) -> None:
        super().__init__()
        self.images: list[str] = []
        self.external: list[str] = []
        self.ids: list[str] = []
        self.scripts = 0

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.images.append(a.get("src", ""))
        if tag == "script":
            self.scripts += 1
        for key in ("src", "href"):
            if a.get(key) and not a[key].startswith(("data:", "#")):
                self.external.append(a[key])
        if "id" in a:
            self.ids.append(a["id"])


def parse(html: str) -> Page:
    page = Page()
    page.feed(html)
    return page


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("report")
    real = get_system("billings").simulate(900, None, 11)
    pd.DataFrame({"u": real.u, "z": real.z}).to_csv(tmp / "data.csv", index=False)
    code = main(["fit", str(tmp / "data.csv"), "--input", "u", "--output", "z", "--candidates", CANDS, "--split", "600",
                 "--method", "bootstrap", "--select", "significance", "--n-bootstrap", "60", "--seed", "3",
                 "--json", str(tmp / "fit.json"),
                 "--model-out", str(tmp / "model.json"), "--report", str(tmp / "fit.html")])
    assert code == 0
    return tmp


def test_fit_report_is_self_contained_and_complete(fitted):
    html = (fitted / "fit.html").read_text()
    page = parse(html)
    assert page.external == [] and page.scripts == 0  # nothing fetched: the file works offline
    assert {"equation", "coefficients", "detection", "history", "data-identification", "data-validation",
            "bootstrap", "provenance", "files"} <= set(page.ids)
    assert len(page.images) == 8 and all(src.startswith("data:image/png;base64,") for src in page.images)
    fit = json.loads((fitted / "fit.json").read_text())
    model = narmax.NarmaxModel.load(fitted / "model.json")
    for term in model.term_names:
        assert f">{term}<" in html
    assert "bootstrap percentile" in html and "θ0" in html
    assert "&lt; 0.017" in html  # an achieved significance level of 0 with B = 60 replicates: below 1/B
    assert fit["provenance"]["data"][0]["sha256"] in html
    assert "Not shown" not in html


def test_fit_json_provenance_and_replicates(fitted):
    fit = json.loads((fitted / "fit.json").read_text())
    prov = fit["provenance"]
    assert prov["data"][0]["sha256"] == hashlib.sha256((fitted / "data.csv").read_bytes()).hexdigest()
    assert prov["data_options"]["split"] == 600 and prov["seed"] == 3 and prov["narmax_version"] == narmax.__version__
    assert prov["candidates_spec"] == fit["candidates_spec"]
    boot = fit["bootstrap_replicates"]
    values = np.array(boot["values"], dtype=float)
    assert boot["terms"] == fit["terms"] and values.shape == (len(fit["terms"]), 60)
    # the stored replicates are the ones the reported statistics came from
    np.testing.assert_allclose(values.std(axis=1, ddof=1), fit["std_errors"], rtol=1e-10)
    lo, hi = np.quantile(values, [0.025, 0.975], axis=1, method="weibull")
    np.testing.assert_allclose(lo, fit["ci_low"], rtol=1e-10)
    np.testing.assert_allclose(hi, fit["ci_high"], rtol=1e-10)


def test_report_of_the_fit_json_reads_the_data_again(fitted, capsys):
    out = fitted / "again.html"
    code, stdout, err = run(["report", fitted / "fit.json", "--out", out], capsys)
    assert code == 0 and err == "", err
    page = parse(out.read_text())
    assert len(page.images) == 8 and "unchanged" in out.read_text()


def test_report_of_a_fit_whose_data_are_gone(fitted, tmp_path, capsys):
    shutil.copy(fitted / "fit.json", tmp_path / "fit.json")
    fit = json.loads((tmp_path / "fit.json").read_text())
    for entry in fit["provenance"]["data"]:
        entry["path"] = entry["absolute_path"] = str(tmp_path / "gone.csv")
    (tmp_path / "fit.json").write_text(json.dumps(fit))
    out = tmp_path / "r.html"
    code, _, err = run(["report", tmp_path / "fit.json", "--out", out], capsys)
    assert code == 0
    assert "warning: not shown: The identification data:" in err and "is no longer there" in err
    html = out.read_text()
    page = parse(html)
    assert "missing" in page.ids and "no longer there" in html
    assert len(page.images) == 2  # history and bootstrap figures still shown; no data figures
    assert ">missing<" in html  # the file table names the state


def test_report_of_changed_data_warns(fitted, tmp_path, capsys):
    shutil.copy(fitted / "data.csv", tmp_path / "data.csv")
    fit = json.loads((fitted / "fit.json").read_text())
    with open(tmp_path / "data.csv", "a") as f:
        f.write("0.1,0.2\n")
    for entry in fit["provenance"]["data"]:
        entry["path"] = entry["absolute_path"] = str(tmp_path / "data.csv")
    (tmp_path / "fit.json").write_text(json.dumps(fit))
    code, _, err = run(["report", tmp_path / "fit.json", "--out", tmp_path / "r.html"], capsys)
    assert code == 0 and "changed since the fit (SHA-256 differs)" in err
    assert ">changed<" in (tmp_path / "r.html").read_text()


def test_report_of_a_model_file_with_data(fitted, capsys):
    out = fitted / "model.html"
    code, _, err = run(["report", fitted / "model.json", "--out", out], capsys)
    assert code == 0 and "a model file records no data" in err
    assert len(parse(out.read_text()).images) == 0
    code, _, err = run(["report", fitted / "model.json", "--data", fitted / "data.csv", "--out", out], capsys)
    assert code == 0, err
    html = out.read_text()
    assert len(parse(html).images) == 3 and "data-validation" in parse(html).ids
    assert "detection history and settings" in html  # said to be missing from a model file


def test_ttest_report_has_no_bootstrap_section(tmp_path, capsys):
    real = get_system("billings").simulate(500, None, 2)
    pd.DataFrame({"u": real.u, "z": real.z}).to_csv(tmp_path / "d.csv", index=False)
    code, _, err = run(["fit", tmp_path / "d.csv", "--input", "u", "--output", "z", "--candidates", CANDS,
                        "--method", "ttest", "--json", tmp_path / "f.json", "--report", tmp_path / "r.html"], capsys)
    assert code == 0, err
    html = (tmp_path / "r.html").read_text()
    assert "bootstrap" not in parse(html).ids and "Student t" in html
    assert "bootstrap_replicates" not in json.loads((tmp_path / "f.json").read_text())


def test_html_is_escaped(tmp_path, capsys):
    real = get_system("billings").simulate(400, None, 2)
    pd.DataFrame({"<b>u</b>": real.u, "z&y": real.z}).to_csv(tmp_path / "d.csv", index=False)
    code, _, err = run(["fit", tmp_path / "d.csv", "--input", "<b>u</b>", "--output", "z&y", "--candidates", CANDS,
                        "--method", "ttest", "--report", tmp_path / "r.html"], capsys)
    assert code == 0, err
    html = (tmp_path / "r.html").read_text()
    assert "<b>u</b>" not in html and "&lt;b&gt;u&lt;/b&gt;" in html and "z&amp;y" in html


@pytest.mark.parametrize("extra, message", [
    (["--out", "{tmp}/r.txt"], "--out"),
    (["--out", "{tmp}/no/such/r.html"], "does not exist"),
    (["--data", "{tmp}/data.csv", "--input", "u,z", "--out", "{tmp}/r.html"], "the model has 1 input(s)"),
])
def test_bad_report_input(fitted, capsys, extra, message):
    extra = [a.replace("{tmp}", str(fitted)) for a in extra]
    before = set(fitted.iterdir())
    code, stdout, err = run(["report", fitted / "fit.json", *extra], capsys)
    assert code == 2 and stdout == "" and err.startswith("error: ") and err.count("\n") == 1 and message in err, err
    assert set(fitted.iterdir()) == before


def test_fit_report_refused_before_the_fit(tmp_path, capsys):
    real = get_system("billings").simulate(300, None, 2)
    pd.DataFrame({"u": real.u, "z": real.z}).to_csv(tmp_path / "d.csv", index=False)
    code, stdout, err = run(["fit", tmp_path / "d.csv", "--input", "u", "--output", "z", "--candidates", CANDS,
                             "--json", tmp_path / "f.json", "--report", tmp_path / "r.pdf"], capsys)
    assert code == 2 and stdout == "" and "--report" in err
    assert not (tmp_path / "f.json").exists()


def test_report_of_an_older_fit_json_without_provenance(fitted, tmp_path, capsys):
    fit = json.loads((fitted / "fit.json").read_text())
    del fit["provenance"], fit["bootstrap_replicates"]
    (tmp_path / "old.json").write_text(json.dumps(fit))
    code, _, err = run(["report", tmp_path / "old.json", "--out", tmp_path / "r.html"], capsys)
    assert code == 0
    html = (tmp_path / "r.html").read_text()
    assert "does not record its data files" in html and "holds no replicates" in html
    assert re.search(r"<h2 id=\"detection\">", html)
