"""Fuzz tests (issue 13): the term parser, the candidate-spec parser, the CSV reader and the model-file reader
take random text and random bytes without raising anything but the library's own errors, without hanging
(bounded input, a deadline per example) and without allocating more than the size limits allow.

The examples are drawn deterministically (``derandomize=True``) and no example database is written.
"""

from __future__ import annotations

import tracemalloc
from datetime import timedelta

import hypothesis.strategies as st
import numpy as np
from hypothesis import HealthCheck, given, settings

from narmax import NarmaxError, NarmaxModel, Term
from narmax.candidates import count_spec, parse_spec
from narmax.io import load_record, read_table
from narmax.limits import override_limits

FUZZ = settings(derandomize=True, database=None, deadline=timedelta(seconds=5), max_examples=300,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

#: The size limit under which the spec parser is fuzzed, and the memory that may take (terms of ~450 bytes).
FUZZ_MAX_CANDIDATES = 300
FUZZ_MAX_BYTES = 8 * 1024**2

TERM_ALPHABET = "uze0123456789n()[]-+*^,. " + "tanhsigmoidsatlin" + "x1"
term_text = st.text(alphabet=TERM_ALPHABET, max_size=60) | st.text(max_size=60)


def term_like() -> st.SearchStrategy[str]:
    """Text built from the pieces of real terms, so the fuzz reaches deep into the parser."""
    signal = st.sampled_from(["u", "u1", "u2", "z", "e", "y", "U"])
    lag = st.sampled_from(["n", "n-1", "n-0", "n-17", "n+1", "n-", "n-99999999999999999999", "m-1", "n-1.5"])
    lagged = st.builds(lambda s, lg: f"{s}({lg})", signal, lag)
    power = st.sampled_from(["", "^2", "^1", "^0", "^-1", "^2.5", "^", "^99999999999999999999"])
    factor = st.builds(lambda a, p: a + p, lagged, power)
    product = st.lists(factor, min_size=1, max_size=4).map("*".join)
    basis = st.sampled_from(["tanh", "sigmoid", "satlin", "nope", "TANH"])
    param = st.sampled_from(["", ",0.3", ",1.0", ",0", ",-2", ",nan", ",1e999", ",", ",x"])
    call = st.builds(lambda b, x, p: f"{b}[{x}{p}]", basis, product, param)
    nested = st.recursive(call, lambda inner: st.builds(lambda b, x: f"{b}[{x}]", basis, inner), max_leaves=4)
    return st.one_of(product, call, nested, st.just("1"), st.builds(lambda a, b: f"{a}*{b}", product, call))


@FUZZ
@given(st.one_of(term_text, term_like()))
def test_term_parser_takes_any_text(text):
    try:
        term = Term.parse(text)
    except NarmaxError:
        return
    again = Term.parse(str(term))  # what parses prints canonically and parses back to the same term
    assert again == term and str(again) == str(term)


def test_deeply_nested_terms_are_refused_not_a_recursion_error():
    import pytest

    for depth in (60, 5000):
        with pytest.raises(NarmaxError):
            Term.parse("tanh[" * depth + "u(n-1)" + "]" * depth)


SPEC_ALPHABET = "polyadtivesrm:=,;0123456789unzeb()[]-^* ."
spec_text = st.text(alphabet=SPEC_ALPHABET, max_size=80) | st.text(max_size=80)


def spec_like() -> st.SearchStrategy[str]:
    """Specs with every required key and random (mostly small, also huge, negative, malformed) values."""
    small = st.integers(0, 6).map(str)
    odd = st.sampled_from(["", "x", "1.5", "-1", "99999999999999", "1e3", " 4 ", "-0", "9" * 30, "nan", "inf"])
    value = st.one_of(small, small, small, odd)
    scale = st.sampled_from(["0.3", "1", "2.5", "0", "-1", "nan", "inf", "1e-300", "x"])
    basis = st.sampled_from(["tanh", "sigmoid", "satlin", "nope", ""])
    extra = st.lists(st.builds(lambda k, v: f"{k}={v}", st.sampled_from(
        ["umin", "nu1", "nu2", "umin2", "nu0", "nu9", "deg", "nz"]), value), max_size=2)

    def join(kind, required, optional):
        parts = [f"{k}={v}" for k, v in required] + optional
        return f"{kind}:" + ",".join(parts)

    lags = st.tuples(*(st.tuples(st.just(k), value) for k in ("nu", "nz", "ne")))
    poly = st.builds(lambda lg, d, o: join("poly", [*lg, ("degree", d)], o), lags, value, extra)
    additive = st.builds(lambda lg, b, su, o: join("additive", [*lg, ("basis", b), ("su", su)], o), lags, basis,
                         scale, extra)
    other = st.builds(lambda k, b: f"{k}:{b}", st.sampled_from(["Poly", "", "x", "poly ", " terms"]),
                      st.text(alphabet=SPEC_ALPHABET, max_size=30))
    terms = st.lists(term_like(), max_size=6).map(lambda t: "terms:" + ";".join(t))
    return st.one_of(poly, additive, terms, other)


@FUZZ
@given(st.one_of(spec_text, spec_like()), st.integers(1, 3))
def test_spec_parser_takes_any_text_within_the_limits(spec, n_inputs):
    with override_limits(max_candidates=FUZZ_MAX_CANDIDATES):
        tracemalloc.start()
        try:
            try:
                cset = parse_spec(spec, n_inputs)
            except NarmaxError:
                cset = None
            _, peak = tracemalloc.get_traced_memory()
        finally:
            tracemalloc.stop()
        assert peak < FUZZ_MAX_BYTES, (spec, peak)
        if cset is not None:
            assert 0 < len(cset) <= FUZZ_MAX_CANDIDATES
            assert count_spec(spec, n_inputs) == len(cset)
            assert parse_spec(cset.spec, n_inputs).texts == cset.texts  # the canonical spec gives the same set


CSV_ALPHABET = "0123456789.,;\t -+eE#%\"'\nuzabc\r"


@st.composite
def csv_like(draw):
    """A delimited file with a header, rows of varying field counts and tokens, comments and blank lines.

    Returns the bytes, the header, the (row, line) of the first row whose field count differs from the
    header's, and whether the separator is visible in the header or the first row (a file of one column whose
    first row has one field does not show it, so a later row's separator reads as part of a value).
    """
    sep = draw(st.sampled_from([",", ";", "\t", " "]))
    width = draw(st.integers(1, 4))
    names = draw(st.lists(st.sampled_from(["u", "z", "y", "u1", "u2", "t", "" if sep != " " else "w"]),
                          min_size=width, max_size=width))
    if not any(names):
        names[0] = "u"  # a line of separators only is a blank line, not a header
    token = st.one_of(st.floats(-1e6, 1e6, allow_nan=False).map(repr), st.integers(-99, 99).map(str),
                      st.sampled_from(["nan", "x", "1e999", "-inf"] + ([""] if sep != " " else [])))
    n_rows = draw(st.integers(1, 12))
    lines = [f"# comment {i}" for i in range(draw(st.integers(0, 2)))] + [sep.join(names)]
    first_bad = None
    counts = []
    for row in range(1, n_rows + 1):
        if draw(st.integers(0, 9)) == 0:
            lines.append("")  # a blank line is skipped, not a row
        count = width if draw(st.integers(0, 5)) else draw(st.integers(1, 5))
        counts.append(count)
        fields = [draw(token) for _ in range(count)]
        if count == 1 and fields[0] == "":
            fields[0] = "0"
        lines.append(sep.join(fields))
        if count != width and first_bad is None:
            first_bad = (row, len(lines))
    visible = width > 1 or counts[0] > 1
    return ("\n".join(lines) + "\n").encode(), names, first_bad, visible


@settings(FUZZ, max_examples=300)
@given(csv_like())
def test_csv_reader_counts_fields_and_names_the_row(tmp_path_factory, case):
    content, names, first_bad, visible = case
    path = tmp_path_factory.mktemp("fuzz") / "data.csv"
    path.write_bytes(content)
    duplicated = len({n for n in names if n}) != len([n for n in names if n])
    numeric_header = all(n.lstrip("-").replace(".", "", 1).isdigit() for n in names)
    try:
        df = read_table(path)
    except NarmaxError as exc:
        message = str(exc)
        # without a visible separator the reader splits on white space, where a trailing tab is no field
        # (a later row may then be the first one it counts wrong)
        if "field(s), expected" in message and not numeric_header and visible:
            assert first_bad is not None and message.startswith(f"row {first_bad[0]} of "), (message, first_bad)
            assert f"(line {first_bad[1]})" in message, (message, first_bad)
        return
    assert not duplicated, names
    if visible:
        assert first_bad is None, (first_bad, content)
        assert df.shape[1] == len(names)


@settings(FUZZ, max_examples=200)
@given(st.one_of(st.binary(max_size=600), st.text(alphabet=CSV_ALPHABET, max_size=600).map(str.encode),
                 st.text(max_size=300).map(lambda t: t.encode("utf-8", "surrogatepass"))))
def test_csv_reader_takes_any_bytes(tmp_path_factory, content):
    path = tmp_path_factory.mktemp("fuzz") / "data.csv"
    path.write_bytes(content)
    tracemalloc.start()
    try:
        try:
            df = read_table(path)
        except NarmaxError:
            return
        assert df.shape[0] >= 1 and df.shape[1] >= 1
        assert len(set(df.columns)) == len(df.columns)  # duplicate names never pass silently
        columns = list(df.columns)
        if len(columns) >= 2:
            try:
                rec = load_record(path, columns[0], columns[1])
            except NarmaxError:
                pass
            else:
                assert np.all(np.isfinite(rec.u)) and np.all(np.isfinite(rec.z))
    finally:
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    assert peak < 64 * 1024**2


@settings(FUZZ, max_examples=200)
@given(st.one_of(st.text(max_size=300), st.recursive(
    st.none() | st.booleans() | st.floats() | st.integers() | st.text(max_size=10),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(
        st.sampled_from(["format", "version", "terms", "coefficients", "std_errors", "n_inputs", "inputs",
                         "statistics", "info", "alpha", "dof", "interval", "estimator", "output", "sigma2"]),
        children, max_size=8),
    max_leaves=12).map(lambda obj: __import__("json").dumps(obj))))
def test_model_reader_takes_any_json(text):
    try:
        model = NarmaxModel.from_json(text)
    except NarmaxError:
        return
    assert np.all(np.isfinite(model.coefficients)) and len(model.coefficients) == len(model.terms)
