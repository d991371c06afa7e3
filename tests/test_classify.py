"""The one structure classifier (paper Sec. VI), shared by the demo, the Monte-Carlo study and benchmarks."""

from __future__ import annotations

from narmax.studies.classify import classify_structure


def test_exact_over_under() -> None:
    truth = ["z(n-1)", "u(n-2)"]
    assert classify_structure(["u(n-2)", "z(n-1)"], truth).verdict == "exact"
    over = classify_structure(["u(n-2)", "z(n-1)", "1"], truth)
    assert over.verdict == "over" and over.spurious == ("1",) and over.missing == ()
    assert classify_structure(["u(n-2)"], truth).verdict == "under"
    under = classify_structure(["u(n-2)", "1"], truth)  # spurious terms do not rescue a missing true term
    assert under.verdict == "under" and under.missing == ("z(n-1)",) and under.spurious == ("1",)
    assert classify_structure([], truth).verdict == "under"


def test_terms_are_compared_in_canonical_form() -> None:
    verdict = classify_structure(["z(n-1)*u(n-1)", "tanh[u(n),1.0]"], ["u(n-1)*z(n-1)", "tanh[u(n)]"])
    assert verdict.verdict == "exact"
    assert classify_structure(["u(n-1)"], ["u(n-1)"]).to_dict() == {"verdict": "exact", "missing": [],
                                                                      "spurious": []}


def test_missing_and_spurious_are_in_canonical_order() -> None:
    verdict = classify_structure(["u(n-3)", "u(n-1)"], ["z(n-2)", "z(n-1)"])
    assert verdict.missing == ("z(n-1)", "z(n-2)") and verdict.spurious == ("u(n-1)", "u(n-3)")
