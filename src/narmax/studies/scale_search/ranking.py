"""Ranking the models of a scale search by their cross-validated percent fit (VAF).

The models are sorted by the validation VAF named by ``select`` (``"free_run"`` by default, see
:mod:`narmax.studies.scale_search`), then by fewer terms, then by the other validation VAF, then by the scales;
a diverged free run counts as −∞ and failed combinations take no part.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from ...errors import ParameterError
from .._checks import check_int

__all__ = ["SELECT_OPTIONS", "rank_results"]

#: Which cross-validated VAF ranks the models.
SELECT_OPTIONS = ("free_run", "one_step")


def _vaf_of(result: Mapping[str, Any], select: str) -> float:
    v = (result.get("validation_fit") or {}).get(f"{select}_vaf")
    try:
        v = float(v)
    except (TypeError, ValueError):
        return -math.inf
    return v if math.isfinite(v) else -math.inf


def _check_select(select: str) -> str:
    if select not in SELECT_OPTIONS:
        raise ParameterError(f"select must be one of {', '.join(SELECT_OPTIONS)}; got {select!r}")
    return select


def rank_results(
    results: Mapping[str, Mapping[str, Any]], select: str = "free_run", max_terms: int | None = None
) -> list[str]:
    """Keys of the successful results, best first.

    Parameters
    ----------
    results : mapping
        ``{key: task result}`` as returned by :func:`run_combination`.
    select : {"free_run", "one_step"}, default "free_run"
        The validation VAF that ranks the models.
    max_terms : int, optional
        Only models with at most this many terms take part (a parsimony constraint).

    Returns
    -------
    list of str
        Sorted by the selected validation VAF (descending; a diverged free run counts as −∞), then
        by fewer terms, then by the other validation VAF (descending), then by the scales.
    """
    select = _check_select(select)
    limit = None if max_terms is None else check_int(max_terms, "max_terms", 1)
    other = "one_step" if select == "free_run" else "free_run"

    def order(key: str) -> tuple:
        r = results[key]
        s = r["scales"]
        return (-_vaf_of(r, select), int(r["n_terms"]), -_vaf_of(r, other), s["u"], s["z"], s["e"])

    eligible = (k for k, r in results.items() if r.get("ok") and (limit is None or int(r["n_terms"]) <= limit))
    return sorted(eligible, key=order)


def _ranking_entry(rank: int, key: str, r: Mapping[str, Any]) -> dict[str, Any]:
    vf = r["validation_fit"]
    return {
        "rank": rank,
        "key": key,
        "scales": dict(r["scales"]),
        "n_terms": int(r["n_terms"]),
        "validation_free_run_vaf": vf["free_run_vaf"],
        "validation_one_step_vaf": vf["one_step_vaf"],
        "identification_free_run_vaf": r["fit"]["free_run_vaf"],
        "terms": list(r["terms"]),
    }
