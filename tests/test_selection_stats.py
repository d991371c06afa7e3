"""Slower statistical checks of structure detection (run with ``pytest -m slow``)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from narmax import Design, parse_spec
from narmax.selection import SubsetFitter, select_structure
from narmax.selection.bootstrap import BootstrapTester
from narmax.selection.ttest import t_test_significance
from narmax.systems.benchmarks import get_system

pytestmark = pytest.mark.slow
# the systems S1-S4 of docs/selection.md at their default N
SYSTEMS = {"S1": "poly-a", "S2": "poly-b", "S3": "billings", "S4": "poly-d"}


def _realization(name: str, seed):
    system = get_system(SYSTEMS[name])
    return system.simulate(system.default_n[0], None, seed)


def _design(system):
    return Design(parse_spec(system.candidates).terms, system.record)


def _rates(name: str, method: str, n: int, **options) -> dict[str, float]:
    counts = {"exact": 0, "over": 0, "under": 0}
    for i in range(n):
        system = _realization(name, np.random.SeedSequence([777, i]))
        design = _design(system)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = select_structure(design, method, seed=i, **options)
        sel = {design.term_names[j] for j in res.selected}
        truth = set(system.terms)
        counts["exact" if sel == truth else "over" if truth <= sel else "under"] += 1
    return {k: v / n for k, v in counts.items()}


@pytest.mark.parametrize(
    ("name", "method", "minimum"),
    [
        ("S1", "bootstrap", 0.85),
        ("S1", "ttest", 0.85),
        ("S2", "bootstrap", 0.85),
        ("S3", "bootstrap", 0.65),
        ("S3", "ttest", 0.65),
        ("S4", "bootstrap", 0.85),
    ],
)
def test_exact_rates(name, method, minimum):
    rates = _rates(name, method, 30)
    assert rates["exact"] >= minimum, rates


def test_uncorrected_levels_overfit():
    """The paper's per-term level keeps spurious terms in many realizations (hence Bonferroni)."""
    rates = _rates("S1", "ttest", 30, correction="none")
    assert rates["over"] >= 0.2, rates


def test_els_covariance_calibrates_null_terms():
    """Null-term statistics of the full Billings model: N(0,1) with the ELS covariance, not with Eq. 10."""
    ls, els, fixed, lin = [], [], [], []
    for i in range(60):
        system = _realization("S3", np.random.SeedSequence([555, i]))
        design = _design(system)
        fitter = SubsetFitter(design)
        fit = fitter.els(np.arange(design.p), tol=1e-6, warn=False)
        ls.append(t_test_significance(fit, 0.05, 0.05).extra["t"])
        els.append(t_test_significance(fit, 0.05, 0.05, fitter, "els").extra["t"])
        for kind, out in (("fixed", fixed), ("linearized", lin)):
            tester = BootstrapTester(fitter, 100, i, 0.05 / design.p, 0.05, noise_regressors=kind)
            out.append(np.sign(fit.theta) * tester(fit).extra["boot_z"])
    system = _realization("S3", 0)
    design = _design(system)
    null = [j for j, t in enumerate(design.term_names) if t not in system.terms]
    sd = {
        k: np.array(v)[:, null].std(axis=0).max()
        for k, v in (("ls", ls), ("els", els), ("fixed", fixed), ("lin", lin))
    }
    assert sd["els"] < 1.3 and sd["lin"] < 1.3, sd
    assert sd["ls"] > sd["els"] and sd["fixed"] > sd["lin"], sd
