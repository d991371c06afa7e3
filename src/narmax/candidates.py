"""Candidate-set generators and the text specification of candidate sets (contract §2).

``poly:nu=NU,nz=NZ,ne=NE,degree=L[,umin=0]``
    All monomials up to degree L of u(n-umin)…u(n-NU), z(n-1)…z(n-NZ), e(n-1)…e(n-NE) and the
    constant: the paper's Eq. (4); ``poly:nu=2,nz=2,ne=2,degree=3`` has 120 terms.
``additive:nu=NU,nz=NZ,ne=NE,basis=tanh[,su=S,sz=S,se=S][,umin=0]``
    The paper's Eq. (22): the constant, every lagged term, and the basis function of each lagged
    term with scales su (inputs), sz (output), se (error); ``additive:nu=4,nz=4,ne=4,basis=tanh``
    has 27 terms.
``terms:T1;T2;…``
    An explicit list of canonical terms.

With several inputs every input gets the same lags; ``nu2=…``/``umin2=…`` (per input, numbered
from 1) override them, e.g. ``poly:nu=4,nu2=2,nz=2,ne=0,degree=2``.
"""

from __future__ import annotations

import itertools
import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from .data import input_names_for
from .errors import NarmaxError, SpecError
from .limits import check_candidate_count
from .terms import Lagged, Term, get_basis, parse_terms

__all__ = [
    "CandidateSet",
    "parse_spec",
    "polynomial_candidates",
    "additive_candidates",
    "polynomial_count",
    "count_spec",
]


@dataclass(frozen=True)
class CandidateSet:
    """An ordered list of distinct candidate terms and the spec that produced it.

    Attributes
    ----------
    terms : tuple of Term
        The candidates, in column order of the regressor matrix.
    spec : str
        The candidate-set specification (contract §2) they were generated from.
    """

    terms: tuple[Term, ...]
    spec: str

    def __len__(self) -> int:
        return len(self.terms)

    def __iter__(self):
        return iter(self.terms)

    def __getitem__(self, i: int) -> Term:
        return self.terms[i]

    @property
    def texts(self) -> list[str]:
        """Canonical text of each term."""
        return [str(t) for t in self.terms]

    def max_lag(self) -> int:
        """Largest lag of any signal over the candidate set."""
        return max((t.max_lag() for t in self.terms), default=0)


def polynomial_count(nu: int, nz: int, ne: int, degree: int, umin: int = 0) -> int:
    """Number of terms of a single-input polynomial set by the paper's Eq. (4)."""
    n_vars = (nu - umin + 1) + nz + ne
    return math.comb(n_vars + degree, degree)


def _monomial_count(n_vars: int, degree: int, what: str, *, check: bool = True) -> int:
    """C(n_vars + degree, degree), refused by the candidate limit before it is computed if it is huge."""
    if n_vars > 0 and degree > 0:
        ln_count = math.lgamma(n_vars + degree + 1) - math.lgamma(degree + 1) - math.lgamma(n_vars + 1)
        log10_count = ln_count / math.log(10)
        if log10_count > 300:  # do not compute a number of hundreds of digits
            check_candidate_count(0, what, log10_count=log10_count)
    count = math.comb(n_vars + degree, degree)
    if check:
        check_candidate_count(count, what)
    return count


def _n_variables(nus: Sequence[int], umins: Sequence[int], nz: int, ne: int) -> int:
    return sum(hi - lo + 1 for hi, lo in zip(nus, umins, strict=True)) + nz + ne


def _input_lags(names: Sequence[str], nu: Sequence[int], umin: Sequence[int]) -> list[Lagged]:
    out = []
    for name, hi, lo in zip(names, nu, umin, strict=True):
        out.extend(Lagged(name, k) for k in range(lo, hi + 1))
    return out


def _variables(names, nu, umin, nz, ne) -> list[Lagged]:
    return (
        _input_lags(names, nu, umin)
        + [Lagged("z", k) for k in range(1, nz + 1)]
        + [Lagged("e", k) for k in range(1, ne + 1)]
    )


def polynomial_candidates(
    nu: int | Sequence[int],
    nz: int,
    ne: int,
    degree: int,
    *,
    umin: int | Sequence[int] = 0,
    n_inputs: int = 1,
) -> CandidateSet:
    """All monomials up to ``degree`` in the lagged inputs, outputs and errors, plus the constant.

    Parameters
    ----------
    nu : int or sequence of int
        Maximum input lag (one per input, or shared).
    nz, ne : int
        Maximum output and error lags (lags start at 1).
    degree : int
        Maximum total degree ``l``.
    umin : int or sequence of int, default 0
        Smallest input lag (0 includes u(n), as in the paper's Eq. 4).
    n_inputs : int, default 1
        Number of input channels.

    Returns
    -------
    CandidateSet
    """
    names, nus, umins = _normalise_inputs(nu, umin, n_inputs)
    _check_nonneg(nz=nz, ne=ne)
    if degree < 1:
        raise SpecError(f"degree must be >= 1, got {degree}")
    spec = _poly_spec(nus, umins, nz, ne, degree, n_inputs)
    _monomial_count(_n_variables(nus, umins, nz, ne), degree, f"candidate set {spec!r}")
    variables = _variables(names, nus, umins, nz, ne)
    terms = [Term.constant()]
    for d in range(1, degree + 1):
        for combo in itertools.combinations_with_replacement(variables, d):
            terms.append(Term((v, 1) for v in combo))
    return CandidateSet(tuple(terms), spec)


def additive_candidates(
    nu: int | Sequence[int],
    nz: int,
    ne: int,
    *,
    basis: str = "tanh",
    su: float = 1.0,
    sz: float = 1.0,
    se: float = 1.0,
    umin: int | Sequence[int] = 0,
    n_inputs: int = 1,
) -> CandidateSet:
    """The paper's additive set (Eq. 22): constant, lagged terms and their basis-function images.

    Parameters
    ----------
    nu, nz, ne : int
        Maximum input, output and error lags.
    basis : str, default "tanh"
        Registered basis function name.
    su, sz, se : float, default 1.0
        Basis parameter (scale) for inputs, output and error: ``tanh[u(n-1),su]`` = tanh(u(n-1)/su).
    umin : int or sequence of int, default 0
        Smallest input lag.
    n_inputs : int, default 1
        Number of input channels.

    Returns
    -------
    CandidateSet
    """
    names, nus, umins = _normalise_inputs(nu, umin, n_inputs)
    _check_nonneg(nz=nz, ne=ne)
    try:
        get_basis(basis)
    except NarmaxError as exc:
        raise SpecError(str(exc)) from None
    for label, s in (("su", su), ("sz", sz), ("se", se)):
        if not (math.isfinite(s) and s > 0):
            raise SpecError(f"scale {label} must be positive and finite, got {s}")
    check_candidate_count(1 + 2 * _n_variables(nus, umins, nz, ne),
                          f"candidate set {_lag_spec('additive', nus, umins, nz, ne, n_inputs) + ',basis=' + basis!r}")
    variables = _variables(names, nus, umins, nz, ne)
    linear = [Term(((v, 1),)) for v in variables]
    scale = {"z": sz, "e": se}
    images = [t.apply(basis, scale.get(v.signal, su)) for t, v in zip(linear, variables, strict=True)]
    spec = (
        _lag_spec("additive", nus, umins, nz, ne, n_inputs)
        + f",basis={basis}"
        + "".join(f",{k}={v!r}" for k, v in (("su", su), ("sz", sz), ("se", se)) if v != 1.0)
    )
    return CandidateSet(tuple([Term.constant(), *linear, *images]), spec)


# --------------------------------------------------------------------------- spec text


def parse_spec(spec: str, n_inputs: int = 1) -> CandidateSet:
    """Build a candidate set from its text specification (contract §2).

    Parameters
    ----------
    spec : str
        ``poly:…``, ``additive:…`` or ``terms:…`` (see the module docstring).
    n_inputs : int, default 1
        Number of input channels of the data the set is for.

    Returns
    -------
    CandidateSet

    Raises
    ------
    SpecError
        For an unknown kind, unknown or missing keys, invalid values, or an empty item
        (``terms:u(n-1);;z(n-1)``, ``poly:nu=2,,nz=2``).
    narmax.limits.LimitError
        If the set would have more terms than the candidate limit (checked before it is generated).
    """
    kind, parsed = _read_spec(spec, n_inputs)
    if kind == "terms":
        try:
            terms = parse_terms(parsed)
        except NarmaxError as exc:
            raise SpecError(f"candidate spec: {exc}") from None
        allowed = set(input_names_for(n_inputs)) | {"z", "e"}
        for t in terms:
            extra = t.signals - allowed
            if extra:
                raise SpecError(
                    f"term {str(t)!r} uses signal {sorted(extra)[0]!r}, but the data has inputs "
                    f"{', '.join(input_names_for(n_inputs))}"
                )
        return CandidateSet(tuple(terms), "terms:" + ";".join(str(t) for t in terms))
    if kind == "poly":
        nu, nz, ne, degree, umin = parsed
        return polynomial_candidates(nu, nz, ne, degree, umin=umin, n_inputs=n_inputs)
    nu, nz, ne, basis, scales, umin = parsed
    return additive_candidates(nu, nz, ne, basis=basis, umin=umin, n_inputs=n_inputs, **scales)


def count_spec(spec: str, n_inputs: int = 1, *, check: bool = True) -> int:
    """Number of terms of a candidate spec, without generating them (instant even for huge sets).

    Parameters
    ----------
    spec : str
        ``poly:…``, ``additive:…`` or ``terms:…``.
    n_inputs : int, default 1
        Number of input channels.
    check : bool, default True
        Refuse a count above the candidate limit (counts too large to compute, above 10^300, are always
        refused).

    Returns
    -------
    int
        The count (for ``terms:`` the number of listed terms).

    Raises
    ------
    SpecError
        As :func:`parse_spec`, for a malformed spec.
    narmax.limits.LimitError
        If the count exceeds the candidate limit.
    """
    kind, parsed = _read_spec(spec, n_inputs, check=check)
    if kind == "terms":
        return len(parsed)
    nus, umins = parsed[0], parsed[-1]
    _normalise_inputs(nus, umins, n_inputs)
    nz, ne = parsed[1], parsed[2]
    _check_nonneg(nz=nz, ne=ne)
    n_vars = _n_variables(nus, umins, nz, ne)
    if kind == "poly":
        if parsed[3] < 1:
            raise SpecError(f"degree must be >= 1, got {parsed[3]}")
        return _monomial_count(n_vars, parsed[3], f"candidate spec {spec!r}", check=check)
    count = 1 + 2 * n_vars
    if check:
        check_candidate_count(count, f"candidate spec {spec!r}")
    return count


def _read_spec(spec: str, n_inputs: int, *, check: bool = True) -> tuple[str, Any]:
    """The kind of a spec and its checked values (term texts, or the lags and options), nothing generated."""
    if not isinstance(spec, str) or ":" not in spec:
        raise SpecError(f"malformed candidate spec {spec!r}: expected KIND:… with KIND poly, additive or terms")
    _check_n_inputs(n_inputs)
    kind, _, body = spec.partition(":")
    kind = kind.strip()
    if kind == "terms":
        texts = [t.strip() for t in body.split(";")]
        if not body.strip():
            raise SpecError("candidate spec 'terms:' lists no terms")
        empty = [i + 1 for i, t in enumerate(texts) if not t]
        if empty:
            raise SpecError(f"candidate spec {_short(spec)!r} has an empty term (item {empty[0]} of {len(texts)}); "
                            "separate terms by one ';'")
        if check:
            check_candidate_count(len(texts), f"candidate spec {_short(spec)!r}")
        return kind, texts
    if kind not in ("poly", "additive"):
        raise SpecError(f"unknown candidate spec kind {kind!r} (expected poly, additive or terms)")
    values = _parse_keyvals(spec, body)
    nu, umin = _per_input(values, n_inputs, spec)
    common = {"nu", "nz", "ne", "umin"} | {k for k in values if k[:2] == "nu" or k[:4] == "umin"}
    if kind == "poly":
        allowed = common | {"degree"}
        _reject_unknown(values, allowed, spec)
        nz, degree = (_int(values, k, spec) for k in ("nz", "degree"))
        ne = _int(values, "ne", spec, 0)  # no noise terms unless asked for (a NARX set)
        return kind, (nu, nz, ne, degree, umin)
    allowed = common | {"basis", "su", "sz", "se"}
    _reject_unknown(values, allowed, spec)
    nz = _int(values, "nz", spec)
    ne = _int(values, "ne", spec, 0)
    basis = values.get("basis")
    if basis is None:
        raise SpecError(f"candidate spec {spec!r} is missing basis=…")
    scales = {k: _float(values, k, spec, 1.0) for k in ("su", "sz", "se")}
    return kind, (nu, nz, ne, basis, scales, umin)


def _short(text: str, width: int = 80) -> str:
    return text if len(text) <= width else text[: width - 3] + "..."


def _check_n_inputs(n_inputs: int) -> None:
    if isinstance(n_inputs, bool) or not isinstance(n_inputs, numbers.Integral):
        raise SpecError(f"n_inputs must be an integer >= 1, got {n_inputs!r}")
    if n_inputs < 1:
        raise SpecError(f"n_inputs must be >= 1, got {n_inputs}")
    check_candidate_count(int(n_inputs) + 1, f"a candidate set for {int(n_inputs):,} inputs")


def _parse_keyvals(spec: str, body: str) -> dict[str, str]:
    values: dict[str, str] = {}
    parts = body.split(",")
    for i, part in enumerate(parts):
        part = part.strip()
        if not part:
            if i == len(parts) - 1 and len(parts) > 1:
                raise SpecError(f"malformed candidate spec {spec!r}: it ends with ','")
            raise SpecError(f"malformed candidate spec {spec!r}: empty item {i + 1} (expected key=value)")
        key, eq, val = part.partition("=")
        if not eq or not key.strip() or not val.strip():
            raise SpecError(f"malformed candidate spec {spec!r}: expected key=value, got {part!r}")
        key = key.strip()
        if key in values:
            raise SpecError(f"candidate spec {spec!r} sets {key!r} twice")
        values[key] = val.strip()
    return values


def _reject_unknown(values: dict[str, str], allowed: set[str], spec: str) -> None:
    for key in values:
        if key not in allowed:
            raise SpecError(f"unknown key {key!r} in candidate spec {spec!r}")


def _int(values: dict[str, str], key: str, spec: str, default: int | None = None) -> int:
    if key not in values:
        if default is None:
            raise SpecError(f"candidate spec {spec!r} is missing {key}=…")
        return default
    try:
        v = int(values[key])
    except ValueError:
        raise SpecError(f"{key} must be an integer in candidate spec {spec!r}, got {values[key]!r}") from None
    if v < 0:
        raise SpecError(f"{key} must be >= 0 in candidate spec {spec!r}, got {v}")
    return v


def _float(values: dict[str, str], key: str, spec: str, default: float) -> float:
    if key not in values:
        return default
    try:
        return float(values[key])
    except ValueError:
        raise SpecError(f"{key} must be a number in candidate spec {spec!r}, got {values[key]!r}") from None


def _per_input(values: dict[str, str], n_inputs: int, spec: str) -> tuple[list[int], list[int]]:
    nu = _int(values, "nu", spec)
    umin = _int(values, "umin", spec, 0)
    nus = [_int(values, f"nu{i + 1}", spec, nu) for i in range(n_inputs)]
    umins = [_int(values, f"umin{i + 1}", spec, umin) for i in range(n_inputs)]
    for key in values:
        if key.startswith(("nu", "umin")) and key not in ("nu", "umin"):
            idx = key[2:] if key.startswith("nu") else key[4:]
            if not idx.isdigit() or not 1 <= int(idx) <= n_inputs:
                raise SpecError(f"key {key!r} in candidate spec {spec!r} names no input (there are {n_inputs})")
    return nus, umins


def _normalise_inputs(nu, umin, n_inputs: int) -> tuple[list[str], list[int], list[int]]:
    _check_n_inputs(n_inputs)
    names = input_names_for(n_inputs)
    nus = [int(nu)] * n_inputs if isinstance(nu, int) else [int(v) for v in nu]
    umins = [int(umin)] * n_inputs if isinstance(umin, int) else [int(v) for v in umin]
    if len(nus) != n_inputs or len(umins) != n_inputs:
        raise SpecError(f"give one nu and umin per input ({n_inputs} inputs)")
    for hi, lo in zip(nus, umins, strict=True):
        if lo < 0 or hi < 0:
            raise SpecError("input lags must be >= 0")
        if hi < lo:
            raise SpecError(f"nu ({hi}) must be >= umin ({lo})")
    return names, nus, umins


def _check_nonneg(**kw: int) -> None:
    for key, v in kw.items():
        if v < 0:
            raise SpecError(f"{key} must be >= 0, got {v}")


def _lag_spec(kind, nus, umins, nz, ne, n_inputs) -> str:
    text = f"{kind}:nu={nus[0]},nz={nz},ne={ne}"
    if umins[0] != 0:
        text += f",umin={umins[0]}"
    for i in range(1, n_inputs):
        if nus[i] != nus[0]:
            text += f",nu{i + 1}={nus[i]}"
        if umins[i] != umins[0]:
            text += f",umin{i + 1}={umins[i]}"
    return text


def _poly_spec(nus, umins, nz, ne, degree, n_inputs) -> str:
    lag = _lag_spec("poly", nus, umins, nz, ne, n_inputs)
    head, _, rest = lag.partition(",ne=")
    ne_part, _, tail = rest.partition(",")
    return f"{head},ne={ne_part},degree={degree}" + (f",{tail}" if tail else "")
