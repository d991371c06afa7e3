"""The outcome of a scale search: every combination's result, the ranking, the winner and BEST.json."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...errors import NarmaxError, ParameterError
from ...model import NarmaxModel
from .grid import scale_key
from .ranking import _ranking_entry, rank_results

__all__ = ["ScaleSearchResult"]


@dataclass
class ScaleSearchResult:
    """Outcome of :func:`scale_search`.

    Attributes
    ----------
    results : dict
        ``{key: task result}`` for every combination of the grid (see :func:`run_combination`).
    grid : list of (float, float, float)
        The combinations, in grid order.
    select : str
        The validation VAF that ranks the models (``"free_run"`` or ``"one_step"``).
    config : dict
        The settings (also the store configuration).
    elapsed_s : float
        Wall time of the search (including results read from the store).
    jobs : int
        Number of workers.
    scheduler : str or None
        The Dask scheduler, if one was used.
    n_computed : int
        Combinations computed in this call (the others came from the store).
    store_path : str or None
        The result store.
    max_terms : int or None
        Parsimony constraint of the ranking: only models with at most this many terms can win.
    """

    results: dict[str, dict[str, Any]]
    grid: list[tuple[float, float, float]]
    select: str = "free_run"
    config: dict[str, Any] = field(default_factory=dict)
    elapsed_s: float = 0.0
    jobs: int = 1
    scheduler: str | None = None
    n_computed: int = 0
    store_path: str | None = None
    max_terms: int | None = None

    @property
    def keys(self) -> list[str]:
        """Task keys in grid order."""
        return [scale_key(s) for s in self.grid]

    @property
    def collapsed(self) -> list[str]:
        """Scale axes that change nothing (``"z"`` without output terms, ``"e"`` without error terms)."""
        return [axis for axis, lag in (("z", "nz"), ("e", "ne")) if self.config.get(lag) == 0]

    @property
    def n_failed(self) -> int:
        """Number of combinations whose estimation failed."""
        return sum(1 for r in self.results.values() if not r.get("ok"))

    def ranked(self, select: str | None = None) -> list[str]:
        """Keys of the successful models, best first (see :func:`rank_results`).

        Parameters
        ----------
        select : {"free_run", "one_step"}, optional
            Ranking criterion (default :attr:`select`).

        Returns
        -------
        list of str
            The ranked keys.
        """
        return rank_results(self.results, select or self.select, self.max_terms)

    @property
    def best_key(self) -> str:
        """Key of the winning combination.

        Raises
        ------
        NarmaxError
            If every combination failed.
        """
        ranked = self.ranked()
        if not ranked:
            if self.n_failed < len(self.results):
                raise NarmaxError(
                    f"no model has at most {self.max_terms} terms (the smallest has "
                    f"{min(int(r['n_terms']) for r in self.results.values() if r.get('ok'))})"
                )
            first = next(iter(self.results.values()), {})
            raise NarmaxError(
                f"all {len(self.results)} scale combinations failed (first error: {first.get('error', '?')})"
            )
        return ranked[0]

    @property
    def best(self) -> dict[str, Any]:
        """The task result of the winner."""
        return self.results[self.best_key]

    @property
    def best_scales(self) -> dict[str, float]:
        """``{u, z, e}`` scales of the winner."""
        return dict(self.best["scales"])

    def best_model(self) -> NarmaxModel:
        """The winning model (rebuilt from its stored fit JSON).

        Returns
        -------
        NarmaxModel
            Terms, coefficients, standard errors and intervals of the winner.
        """
        r = self.best["result"]
        model = NarmaxModel.from_dict(r)
        model.info.update({"method": r.get("method"), "n_samples": r.get("n_samples")})
        return model

    def ranking(self, top: int = 10, select: str | None = None) -> list[dict[str, Any]]:
        """The best ``top`` models: rank, scales, number of terms and validation VAFs.

        Parameters
        ----------
        top : int, default 10
            How many models to list.
        select : {"free_run", "one_step"}, optional
            Ranking criterion (default :attr:`select`).

        Returns
        -------
        list of dict
            ``rank``, ``key``, ``scales`` {u, z, e}, ``n_terms``, ``validation_free_run_vaf``,
            ``validation_one_step_vaf``, ``identification_free_run_vaf``, ``terms``.
        """
        if isinstance(top, bool) or not isinstance(top, (int, np.integer)) or top < 1:
            raise ParameterError(f"top must be a positive integer, got {top!r}")
        keys = self.ranked(select)[: int(top)]
        return [_ranking_entry(i + 1, k, self.results[k]) for i, k in enumerate(keys)]

    def frame(self) -> Any:
        """All combinations as a table.

        Returns
        -------
        pandas.DataFrame
            One row per combination (grid order): ``su``, ``sz``, ``se``, ``ok``, ``n_terms``, the
            identification and validation VAFs (free-run and one-step), ``elapsed_s``, ``error``.
        """
        import pandas as pd

        rows = []
        for key in self.keys:
            r = self.results[key]
            s = r["scales"]
            row = {"su": s["u"], "sz": s["z"], "se": s["e"], "ok": bool(r.get("ok"))}
            if r.get("ok"):
                row |= {
                    "n_terms": r["n_terms"],
                    "free_run_vaf": r["fit"]["free_run_vaf"],
                    "one_step_vaf": r["fit"]["one_step_vaf"],
                    "validation_free_run_vaf": r["validation_fit"]["free_run_vaf"],
                    "validation_one_step_vaf": r["validation_fit"]["one_step_vaf"],
                }
            row |= {"elapsed_s": r.get("elapsed_s"), "error": r.get("error")}
            rows.append(row)
        return pd.DataFrame(rows)

    def best_json(self, top: int = 10) -> dict[str, Any]:
        """BEST.json: the winner's fit JSON (contract §4) plus the search outcome.

        Parameters
        ----------
        top : int, default 10
            Length of ``ranking``.

        Returns
        -------
        dict
            The winner's ``narmax fit`` JSON (``method``, ``alpha``, ``n_bootstrap``, ``seed``,
            ``inputs``, ``output``, ``n_samples``, ``candidates``, ``terms``, ``coefficients``,
            ``std_errors``, ``ci_low``, ``ci_high``, ``fit``, ``validation_fit``, ``history``,
            ``elapsed_s`` …) plus ``scales`` {u, z, e}, ``select``, ``ranking`` (see :meth:`ranking`)
            and ``search`` (grid axes, counts, settings, wall time).
        """
        out = dict(self.best["result"])
        out["equation_latex"] = self.best_model().equation(latex=True)
        out["scales"] = self.best_scales
        out["select"] = self.select
        out["max_terms"] = self.max_terms
        out["ranking"] = self.ranking(top)
        axes = [sorted({g[i] for g in self.grid}) for i in range(3)]
        out["search"] = {
            "n_models": len(self.grid),
            "n_ok": len(self.grid) - self.n_failed,
            "n_failed": self.n_failed,
            "n_computed": self.n_computed,
            "grid": {"u": axes[0], "z": axes[1], "e": axes[2]},
            "collapsed": self.collapsed,
            "nu": self.config.get("nu"),
            "nz": self.config.get("nz"),
            "ne": self.config.get("ne"),
            "umin": self.config.get("umin"),
            "basis": self.config.get("basis"),
            "study_seed": self.config.get("seed"),
            "jobs": self.jobs,
            "scheduler": self.scheduler,
            "store": self.store_path,
            "elapsed_s": self.elapsed_s,
            "validation_n_samples": self.config.get("validation", {}).get("n_samples"),
        }
        return out
