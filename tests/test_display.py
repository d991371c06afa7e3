"""Notebook display: ``_repr_html_`` of models and selection results, and their plotting methods."""

from __future__ import annotations

from html.parser import HTMLParser

import numpy as np
import pytest

import narmax


class Cells(HTMLParser):
    """Text of the table cells of an HTML fragment (and whether tags balance)."""

    def __init__(self) -> None:
        super().__init__()
        self.cells: list[str] = []
        self.stack: list[str] = []
        self._in = False

    def handle_starttag(self, tag, attrs):
        if tag not in ("br", "img", "meta"):
            self.stack.append(tag)
        self._in = tag in ("td", "th")
        if self._in:
            self.cells.append("")

    def handle_endtag(self, tag):
        assert self.stack and self.stack[-1] == tag, (self.stack, tag)
        self.stack.pop()
        self._in = False

    def handle_data(self, data):
        if self._in:
            self.cells[-1] += data


@pytest.fixture(scope="module")
def est():
    rng = np.random.default_rng(3)
    n = 700
    u = rng.uniform(-1, 1, n)
    z = np.zeros(n)
    for k in range(2, n):
        z[k] = 0.5 * z[k - 1] + 0.8 * u[k - 1] + 0.3 * u[k - 2] ** 2 + 0.05 * rng.standard_normal()
    e = narmax.NarmaxRegressor(candidates="poly:nu=2,nz=2,ne=0,degree=2,umin=1", method="bootstrap", seed=0)
    return e.fit(u, z), narmax.Record(u, z)


def test_model_html_has_equations_and_the_table(est):
    e, _ = est
    model = e.model_
    html = model._repr_html_()
    parser = Cells()
    parser.feed(html)
    assert parser.stack == []
    for i, term in enumerate(model.term_names):
        assert term in parser.cells
        row = parser.cells.index(term)
        assert float(parser.cells[row + 1]) == pytest.approx(model.coefficients[i], rel=1e-5)
        assert float(parser.cells[row + 2]) == pytest.approx(model.std_errors[i], rel=1e-4)
    assert model.equation(symbolic=True) in html and model.equation() in html
    assert "bootstrap percentile" in html and "2.5 %" in html and "asl" in html


def test_t_model_shows_t_and_p(est):
    e, rec = est
    m = narmax.NarmaxRegressor(candidates="poly:nu=2,nz=2,ne=0,degree=2,umin=1", method="ttest").fit(rec).model_
    html = m._repr_html_()
    assert "Student t" in html and "<th>t</th>" in html and "<th>p</th>" in html


def test_selection_html_lists_the_history(est):
    e, _ = est
    sel = e.selection_
    html = sel._repr_html_()
    parser = Cells()
    parser.feed(html)
    assert parser.stack == []
    assert sel.term_names == e.model_.term_names and sel.n_candidates == 15
    assert "of\n15 candidates" in html or "of 15 candidates" in html
    removed = [t for h in sel.history for t in h.removed]
    assert removed and all(any(t in c for c in parser.cells) for t in removed)


def test_html_escapes_column_names():
    m = narmax.NarmaxModel(["u(n-1)"], [0.5], input_columns=("<i>x</i>",), output_column="a&b")
    html = m._repr_html_()
    assert "<i>x</i>" not in html and "&lt;i&gt;x&lt;/i&gt;" in html and "a&amp;b" in html


def test_plot_validation_returns_a_figure_with_labelled_fits(est):
    e, rec = est
    fig = e.model_.plot_validation(rec)
    axes = fig.get_axes()
    assert len(axes) == 1
    fit = e.model_.fit_metrics(rec)
    title = axes[0].get_title()
    assert f"VAF {fit['free_run_vaf']:.1f} %" in title and f"NRMSE fit {fit['free_run_nrmse_fit']:.1f} %" in title
    lines = axes[0].get_lines()
    np.testing.assert_allclose(lines[1].get_ydata(), e.model_.simulate(rec, initial="estimate"), equal_nan=True)
    two = e.model_.plot_validation([rec, rec], mode="one_step")
    assert len(two.get_axes()) == 2
    with pytest.raises(narmax.NarmaxError, match="mode"):
        e.model_.plot_validation(rec, mode="free-run")


def test_plot_history_returns_a_figure(est, tmp_path):
    e, _ = est
    fig = e.selection_.plot_history()
    ax_size = fig.get_axes()[0]
    sizes = ax_size.get_lines()[0].get_ydata()
    assert sizes[0] == 15 and sizes[-1] == e.selection_.n_terms
    fig.savefig(tmp_path / "h.png")
    assert (tmp_path / "h.png").stat().st_size > 1000


def test_history_of_a_forward_method_starts_from_no_terms(est):
    _, rec = est
    e = narmax.NarmaxRegressor(candidates="poly:nu=2,nz=2,ne=0,degree=2,umin=1", method="stepwise").fit(rec)
    sizes = e.selection_.plot_history().get_axes()[0].get_lines()[0].get_ydata()
    assert e.selection_.history[0].action == "add"
    assert sizes[0] == 0 and sizes[-1] == e.selection_.n_terms


def test_bootstrap_model_shows_asl_zero_below_one_over_b(est):
    e, _ = est
    model = e.model_
    assert model.info["n_bootstrap"] == 100
    assert np.any(model.statistics["asl"] == 0)
    assert "&lt; 0.01" in model._repr_html_() and "&lt; 0.01" in e.selection_._repr_html_()
    loaded = narmax.NarmaxModel.from_json(model.to_json())
    assert loaded.info["n_bootstrap"] == 100
