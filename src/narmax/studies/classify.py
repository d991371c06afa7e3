"""The one structure classifier of the paper's Sec. VI: exact, over- or under-modelling.

``exact``: only and all true terms; ``over``: all true terms plus spurious ones; ``under``: at least
one true term missing (spurious terms may be present as well — they never rescue a missing term).
Terms are compared in canonical form, so spellings such as ``z(n-1)*u(n-1)`` and
``u(n-1)*z(n-1)`` are the same term.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from ..terms import Term

__all__ = ["StructureVerdict", "classify_structure", "VERDICTS"]

VERDICTS = ("exact", "over", "under")


@dataclass(frozen=True)
class StructureVerdict:
    """How a detected structure compares with the truth.

    Attributes
    ----------
    verdict : {"exact", "over", "under"}
    missing : tuple of str
        True terms that were not selected (canonical text, in canonical order).
    spurious : tuple of str
        Selected terms that are not true terms.
    """

    verdict: str
    missing: tuple[str, ...]
    spurious: tuple[str, ...]

    def to_dict(self) -> dict[str, object]:
        """``{"verdict", "missing", "spurious"}`` with lists, for JSON."""
        return {"verdict": self.verdict, "missing": list(self.missing), "spurious": list(self.spurious)}


def _canonical(terms: Iterable[str | Term]) -> dict[str, Term]:
    out = {}
    for t in terms:
        term = t if isinstance(t, Term) else Term.parse(str(t))
        out[str(term)] = term
    return out


def classify_structure(selected: Iterable[str | Term], true_terms: Iterable[str | Term]) -> StructureVerdict:
    """Classify a detected structure against the true one (paper Sec. VI).

    Parameters
    ----------
    selected : iterable of str or Term
        The detected terms.
    true_terms : iterable of str or Term
        The true terms.

    Returns
    -------
    StructureVerdict
    """
    sel = _canonical(selected)
    true = _canonical(true_terms)
    order = {**sel, **true}
    missing = tuple(sorted(set(true) - set(sel), key=lambda t: order[t].sort_key()))
    spurious = tuple(sorted(set(sel) - set(true), key=lambda t: order[t].sort_key()))
    verdict = "under" if missing else ("over" if spurious else "exact")
    return StructureVerdict(verdict, missing, spurious)
