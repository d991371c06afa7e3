"""Canonical term notation: printing, parsing, round trips and malformed text (contract §1)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from narmax import Term, TermSyntaxError, register_basis
from narmax.candidates import parse_spec
from narmax.terms import BasisCall, Lagged, parse_terms

signals = st.sampled_from(["u", "u1", "u2", "u3", "z", "e"])


@st.composite
def lagged(draw):
    s = draw(signals)
    lag = draw(st.integers(min_value=1 if s in ("z", "e") else 0, max_value=12))
    return Lagged(s, lag)


@st.composite
def terms(draw, depth=1):
    atoms = []
    for _ in range(draw(st.integers(0, 3))):
        if depth > 0 and draw(st.booleans()):
            inner = draw(terms(depth=0).filter(lambda t: not t.is_constant))
            param = draw(st.one_of(st.none(), st.floats(0.01, 10, allow_nan=False)))
            atoms.append((BasisCall(draw(st.sampled_from(["tanh", "sigmoid", "satlin"])), inner, param),
                          draw(st.integers(1, 3))))
        else:
            atoms.append((draw(lagged()), draw(st.integers(1, 4))))
    return Term(atoms)


@settings(max_examples=300, deadline=None)
@given(terms())
def test_canonical_text_round_trips(term):
    text = str(term)
    again = Term.parse(text)
    assert again == term
    assert str(again) == text


@given(st.permutations(["u(n-1)", "z(n-3)^2", "e(n-2)", "u2(n)"]))
def test_factor_order_is_normalised(parts):
    assert str(Term.parse("*".join(parts))) == "u(n-1)*u2(n)*z(n-3)^2*e(n-2)"


@pytest.mark.parametrize(
    ("text", "canonical"),
    [
        ("u(n-1)*u(n-1)", "u(n-1)^2"),
        ("z(n-3) ^ 2 * u(n - 1)", "u(n-1)*z(n-3)^2"),
        ("u(n-0)", "u(n)"),
        ("u(n-1)^1", "u(n-1)"),
        ("tanh[u(n-1),1.0]", "tanh[u(n-1)]"),
        ("tanh[u(n),0.30]", "tanh[u(n),0.3]"),
        ("tanh[u(n-1),2]", "tanh[u(n-1),2.0]"),
        ("1", "1"),
        ("e(n-2)*z(n-2)", "z(n-2)*e(n-2)"),
    ],
)
def test_normalisation(text, canonical):
    assert str(Term.parse(text)) == canonical


@pytest.mark.parametrize(
    "text",
    ["", "u(n+1)", "x(n-1)", "z(n)", "e(n)", "u(n-1)^0", "u(n-1)^-2", "u(n-1)*", "tanh[u(n-1)",
     "tanh[]", "foo[u(n-1)]", "u(m-1)", "u(n-1.5)", "tanh[u(n-1),0]", "u(n-1))", "tanh[1]", "u(n-1)**2"],
)
def test_malformed_terms_raise(text):
    with pytest.raises(TermSyntaxError):
        Term.parse(text)


def test_properties():
    t = Term.parse("u(n-1)^2*z(n-3)*tanh[e(n-4),0.5]")
    assert t.max_lag() == 4 and t.max_lag("z") == 3 and t.max_lag("u") == 1
    assert t.is_noise and t.involves("z") and t.degree == 4
    assert Term.constant().is_constant and str(Term.constant()) == "1"


def test_duplicate_terms_rejected():
    from narmax import DuplicateTermError

    with pytest.raises(DuplicateTermError, match="u\\(n-1\\)\\^2"):
        parse_terms(["u(n-1)^2", "u(n-1)*u(n-1)"])


def test_user_basis_function_without_editing_library():
    register_basis("softsign_test", lambda x, s: (x / s) / (1 + np.abs(x / s)), default_param=1.0, overwrite=True)
    t = Term.parse("softsign_test[u(n-1),0.5]")
    assert str(t) == "softsign_test[u(n-1),0.5]"
    cset = parse_spec("additive:nu=1,nz=1,ne=0,basis=softsign_test,su=0.5")
    assert "softsign_test[u(n-1),0.5]" in cset.texts


def test_latex():
    assert Term.parse("u(n-1)^2*z(n-3)").latex() == "u^{2}(n-1)\\,z(n-3)"
    assert Term.parse("tanh[u(n),0.3]").latex() == "\\tanh[u(n),0.3]"
