"""Candidate sets and their text specs (contract §2)."""

from __future__ import annotations

import math

import pytest

from narmax import SpecError
from narmax.candidates import parse_spec, polynomial_count


def test_paper_counts():
    assert len(parse_spec("poly:nu=2,nz=2,ne=2,degree=3")) == 120 == math.comb(10, 3)
    add = parse_spec("additive:nu=4,nz=4,ne=4,basis=tanh")
    assert len(add) == 27
    assert add.texts[:2] == ["1", "u(n)"] and "tanh[e(n-4)]" in add.texts and "tanh[u(n)]" in add.texts
    assert len(parse_spec("poly:nu=4,nz=4,ne=0,degree=3,umin=1")) == 165


@pytest.mark.parametrize(("nu", "nz", "ne", "l", "umin"), [(2, 2, 2, 3, 0), (3, 1, 0, 2, 1), (1, 0, 0, 4, 0)])
def test_poly_count_matches_eq4(nu, nz, ne, l, umin):
    spec = f"poly:nu={nu},nz={nz},ne={ne},degree={l},umin={umin}"
    cset = parse_spec(spec)
    assert len(cset) == polynomial_count(nu, nz, ne, l, umin)
    # Eq. (4): p_i = p_{i-1} (n_u + n_z + n_e + i) / i with n_u counting lags umin..nu as nu - umin + 1 - 1
    n_lagged = (nu - umin) + nz + ne
    p, pi = 1, 1
    for i in range(1, l + 1):
        pi = pi * (n_lagged + i) // i
        p += pi
    assert len(cset) == p
    assert len(set(cset.terms)) == len(cset)


def test_spec_round_trips():
    for spec in ["poly:nu=2,nz=2,ne=2,degree=3", "additive:nu=4,nz=4,ne=4,basis=tanh,su=0.3,sz=0.5",
                 "poly:nu=3,nz=1,ne=0,degree=2,umin=1"]:
        cset = parse_spec(spec)
        assert parse_spec(cset.spec).texts == cset.texts


def test_ne_defaults_to_zero():
    assert parse_spec("poly:nu=2,nz=2,degree=2").texts == parse_spec("poly:nu=2,nz=2,ne=0,degree=2").texts
    assert parse_spec("additive:nu=2,nz=1,basis=tanh").texts == parse_spec("additive:nu=2,nz=1,ne=0,basis=tanh").texts
    assert not any("e(" in t for t in parse_spec("poly:nu=2,nz=2,degree=2").texts)


def test_scaled_tanh_and_several_inputs():
    cset = parse_spec("additive:nu=1,nz=1,ne=1,basis=tanh,su=0.3,sz=0.5,se=0.7", n_inputs=2)
    assert "tanh[u1(n),0.3]" in cset.texts and "tanh[u2(n-1),0.3]" in cset.texts
    assert "tanh[z(n-1),0.5]" in cset.texts and "tanh[e(n-1),0.7]" in cset.texts
    two = parse_spec("poly:nu=2,nu2=1,nz=0,ne=0,degree=1", n_inputs=2)
    assert two.texts == ["1", "u1(n)", "u1(n-1)", "u1(n-2)", "u2(n)", "u2(n-1)"]


def test_explicit_terms():
    cset = parse_spec("terms:z(n-1); u(n-1)^2 ;tanh[u(n),0.3]")
    assert cset.texts == ["z(n-1)", "u(n-1)^2", "tanh[u(n),0.3]"]


@pytest.mark.parametrize(
    "spec",
    ["poly", "poly:nu=2,nz=2,ne=2", "poly:nu=2,nz=2,ne=2,degree=x", "poly:nu=2,nz=2,ne=2,degree=0",
     "poly:nu=2,nz=-1,ne=2,degree=2", "poly:nu=2,nz=2,ne=2,degree=2,foo=1", "cubic:nu=1",
     "additive:nu=2,nz=2,ne=2", "additive:nu=2,nz=2,ne=2,basis=nope", "additive:nu=2,nz=2,ne=2,basis=tanh,su=0",
     "terms:", "terms:u(n-1);u(n-1)", "terms:u2(n-1)", "poly:nu=1,umin=2,nz=0,ne=0,degree=1",
     "poly:nu=2,nu3=1,nz=0,ne=0,degree=1", "poly:nu=2,nu=3,nz=0,ne=0,degree=1"],
)
def test_bad_specs(spec):
    with pytest.raises(SpecError):
        parse_spec(spec)
