"""Exception types.  Every error the library raises on bad input is a :class:`NarmaxError`.

The CLI turns any ``NarmaxError`` into a one-line ``error: ...`` message and a non-zero exit.
"""

from __future__ import annotations

__all__ = [
    "NarmaxError",
    "DataError",
    "TermSyntaxError",
    "SpecError",
    "DuplicateTermError",
    "RankDeficientError",
    "ELSDivergenceError",
    "SimulationDivergenceError",
    "ParameterError",
    "StoreError",
]


class NarmaxError(ValueError):
    """Base class of all errors raised by narmax on bad input or failed estimation."""


class DataError(NarmaxError):
    """Invalid data: non-finite samples, mismatched lengths, unknown columns, too few samples."""


class TermSyntaxError(NarmaxError):
    """Malformed canonical term text."""


class SpecError(NarmaxError):
    """Malformed or inconsistent candidate-set specification."""


class DuplicateTermError(NarmaxError):
    """The same term appears twice in a term list."""


class RankDeficientError(NarmaxError):
    """The regressor matrix is rank deficient; ``dependent_terms`` names the culprits."""

    def __init__(self, message: str, dependent_terms: list[str] | None = None) -> None:
        super().__init__(message)
        self.dependent_terms = list(dependent_terms or [])


class ELSDivergenceError(NarmaxError):
    """Extended least squares diverged (residuals grew without bound or became non-finite)."""


class SimulationDivergenceError(NarmaxError):
    """A free run left its bounded band where it must not (the start of a simulation-error fit)."""


class ParameterError(NarmaxError):
    """An estimator or function parameter is outside its valid range."""


class StoreError(NarmaxError):
    """A result store is unreadable, unwritable or belongs to a different configuration."""
