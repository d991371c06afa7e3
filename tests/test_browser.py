"""The HTML report and the notebook display in a real headless browser (Debian chromium driven by Playwright).

``make test`` installs chromium where it is missing (root, apt-get); without it, or without the ``playwright``
package, these tests skip.  Playwright's own browser downloads are never used: the system chromium is launched
by its path.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import narmax
from narmax.cli import main
from narmax.systems.benchmarks import get_system

CHROMIUM = Path("/usr/bin/chromium")

pytestmark = pytest.mark.skipif(not CHROMIUM.exists(), reason="no /usr/bin/chromium (make test installs it as root)")


@pytest.fixture(scope="module")
def browser():
    sync_api = pytest.importorskip("playwright.sync_api")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=["--no-sandbox", "--disable-gpu"])
        try:
            yield b
        finally:
            b.close()


def load(browser, path: Path) -> tuple[list[str], list[str], list[dict]]:
    """Open ``path``; its console errors, the URLs it requested besides itself, and its images."""
    page = browser.new_page(viewport={"width": 1200, "height": 900})
    errors: list[str] = []
    requests: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type in ("error", "warning") else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("request", lambda r: requests.append(r.url))
    url = path.resolve().as_uri()
    page.goto(url)
    page.wait_for_load_state("load")
    images = page.evaluate("Array.from(document.images).map(i => ({alt: i.alt, complete: i.complete, "
                           "width: i.naturalWidth, height: i.naturalHeight}))")
    page.close()
    return errors, [u for u in requests if u != url and not u.startswith("data:")], images


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("browser")
    real = get_system("billings").simulate(700, None, 4)
    pd.DataFrame({"u": real.u, "z": real.z}).to_csv(tmp / "d.csv", index=False)
    code = main(["fit", str(tmp / "d.csv"), "--input", "u", "--output", "z", "--candidates",
                 "poly:nu=2,nz=2,ne=1,degree=2,umin=1", "--split", "500", "--method", "bootstrap",
                 "--select", "significance", "--n-bootstrap", "40",
                 "--report", str(tmp / "report.html"), "--json", str(tmp / "fit.json")])
    assert code == 0
    return tmp / "report.html"


def test_report_renders_every_figure_without_errors(browser, report):
    errors, requests, images = load(browser, report)
    assert errors == [] and requests == []
    assert len(images) == 8
    for img in images:
        assert img["complete"] and img["width"] > 0 and img["height"] > 0, img


def test_report_without_data_renders(browser, report, tmp_path, capsys):
    code = main(["report", str(report.parent / "fit.json"), "--out", str(tmp_path / "r.html")])
    assert code == 0
    (report.parent / "d.csv").rename(report.parent / "moved.csv")
    try:
        assert main(["report", str(report.parent / "fit.json"), "--out", str(tmp_path / "gone.html")]) == 0
    finally:
        (report.parent / "moved.csv").rename(report.parent / "d.csv")
    errors, requests, images = load(browser, tmp_path / "gone.html")
    assert errors == [] and requests == [] and len(images) == 2
    assert all(i["width"] > 0 for i in images)


def test_notebook_display_renders(browser, tmp_path):
    rng = np.random.default_rng(1)
    u = rng.uniform(-1, 1, 400)
    z = np.zeros(400)
    for k in range(1, 400):
        z[k] = 0.6 * z[k - 1] + u[k - 1] + 0.01 * rng.standard_normal()
    est = narmax.NarmaxRegressor(candidates="poly:nu=2,nz=1,ne=0,degree=2,umin=1", method="ttest").fit(u, z)
    page = tmp_path / "nb.html"
    page.write_text("<!DOCTYPE html><html><head><meta charset='utf-8'><title>nb</title></head><body>"
                    + est.model_._repr_html_() + est.selection_._repr_html_() + "</body></html>", encoding="utf-8")
    errors, requests, _ = load(browser, page)
    assert errors == [] and requests == []
