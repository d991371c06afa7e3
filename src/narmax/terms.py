"""Term algebra and the canonical text notation of NARMAX terms (contract §1).

A term is a product of *factors*; a factor is an *atom* raised to an integer power.  An atom is
either a lagged signal value (:class:`Lagged`, e.g. ``z(n-3)``) or a basis function applied to a
term (:class:`BasisCall`, e.g. ``tanh[u(n-1),0.3]`` = tanh(u(n-1)/0.3)).  The constant term is
the empty product and prints as ``1``.

Every term has exactly one canonical text form, produced by ``str(term)`` and read back by
:meth:`Term.parse`; the parser also accepts non-canonical spellings (factor order, spaces,
``^1``, repeated factors, ``n-0``) and normalises them.

Adding a basis function
-----------------------
Register a vectorised NumPy function of ``(x, param)`` under a new name, then use it in term text
or candidate specs::

    import numpy as np
    import narmax

    narmax.register_basis("softsign", lambda x, s: (x / s) / (1 + np.abs(x / s)), default_param=1.0)
    narmax.Term.parse("softsign[u(n-1),0.5]")

Built-in bases (``tanh``, ``sigmoid``, ``satlin``) also run inside the compiled free-run and
one-step kernels; a user basis that involves a fed-back signal runs in a (slower) Python loop.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from .errors import TermSyntaxError

__all__ = [
    "Lagged",
    "BasisCall",
    "Term",
    "BasisFunction",
    "register_basis",
    "get_basis",
    "basis_names",
    "signal_order_key",
    "parse_terms",
    "format_param",
]

#: Deepest nesting of basis functions the parser accepts (``tanh[tanh[…]]``).
MAX_NESTING = 20

_SIGNAL_RE = re.compile(r"^(u[1-9][0-9]*|u|z|e)$")


def signal_order_key(signal: str) -> int:
    """Sort key of a signal name: inputs ``u``/``u1``, ``u2``, … first, then ``z``, then ``e``."""
    if signal == "u":
        return 1
    if signal == "z":
        return 1_000_000
    if signal == "e":
        return 1_000_001
    if signal.startswith("u") and signal[1:].isdigit():
        return int(signal[1:])
    raise TermSyntaxError(f"unknown signal name {signal!r} (expected u, u1, u2, …, z or e)")


def format_param(value: float) -> str:
    """Shortest round-tripping text of a basis parameter (Python ``repr`` of the float)."""
    return repr(float(value))


# --------------------------------------------------------------------------- basis functions


@dataclass(frozen=True)
class BasisFunction:
    """A named static nonlinearity usable as ``name[X]`` or ``name[X,param]`` in terms.

    Parameters
    ----------
    name : str
        Identifier used in term text (letters, digits, underscore; starts with a letter).
    func : callable
        Vectorised ``func(x, param) -> ndarray``.
    default_param : float or None
        Parameter value meaning "no parameter": ``name[X]`` is ``name[X,default_param]`` and
        prints without it.  ``None`` means the function takes no parameter at all.
    kernel_id : int
        Identifier of the compiled implementation (0 = none, user functions).
    """

    name: str
    func: Callable[[np.ndarray, float], np.ndarray]
    default_param: float | None = 1.0
    kernel_id: int = 0


_BASES: dict[str, BasisFunction] = {}


def register_basis(
    name: str,
    func: Callable[[np.ndarray, float], np.ndarray],
    *,
    default_param: float | None = 1.0,
    overwrite: bool = False,
) -> BasisFunction:
    """Register a basis function so that terms and candidate specs can use it by name.

    Parameters
    ----------
    name : str
        Name used in term text, e.g. ``"softsign"`` for ``softsign[u(n-1),0.5]``.
    func : callable
        Vectorised ``func(x, param) -> ndarray`` (``param`` is ``default_param`` when omitted).
    default_param : float or None, default 1.0
        Parameter value printed as no parameter; ``None`` for a parameter-free function.
    overwrite : bool, default False
        Replace an existing registration of the same name.

    Returns
    -------
    BasisFunction
        The registered basis.
    """
    if not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", name) or _SIGNAL_RE.match(name):
        raise TermSyntaxError(f"invalid basis function name {name!r}")
    if name in _BASES and not overwrite:
        raise TermSyntaxError(f"basis function {name!r} is already registered (pass overwrite=True)")
    basis = BasisFunction(name, func, default_param, 0)
    _BASES[name] = basis
    return basis


def get_basis(name: str) -> BasisFunction:
    """Return the registered basis function ``name`` (raises :class:`TermSyntaxError` if unknown)."""
    try:
        return _BASES[name]
    except KeyError:
        known = ", ".join(sorted(_BASES))
        raise TermSyntaxError(f"unknown basis function {name!r} (known: {known})") from None


def basis_names() -> list[str]:
    """Names of all registered basis functions."""
    return sorted(_BASES)


_BASES["tanh"] = BasisFunction("tanh", lambda x, s: np.tanh(x / s), 1.0, 1)
_BASES["sigmoid"] = BasisFunction("sigmoid", lambda x, s: 0.5 * (1.0 + np.tanh(0.5 * x / s)), 1.0, 2)
_BASES["satlin"] = BasisFunction("satlin", lambda x, s: np.clip(x / s, -1.0, 1.0), 1.0, 3)


# --------------------------------------------------------------------------- atoms and terms


@dataclass(frozen=True)
class Lagged:
    """The value of a signal ``lag`` samples in the past: ``signal(n-lag)``."""

    signal: str
    lag: int

    def __post_init__(self) -> None:
        signal_order_key(self.signal)
        if not isinstance(self.lag, int | np.integer) or self.lag < 0:
            raise TermSyntaxError(f"lag must be a non-negative integer, got {self.lag!r}")
        if self.signal in ("z", "e") and self.lag == 0:
            raise TermSyntaxError(f"{self.signal}(n) cannot be a regressor: {self.signal} needs lag >= 1")

    def __str__(self) -> str:
        return f"{self.signal}(n)" if self.lag == 0 else f"{self.signal}(n-{self.lag})"

    def sort_key(self) -> tuple:
        return (0, signal_order_key(self.signal), self.lag, "")

    @property
    def signals(self) -> frozenset[str]:
        return frozenset((self.signal,))

    def max_lag(self, signal: str | None = None) -> int:
        return self.lag if signal is None or signal == self.signal else -1


@dataclass(frozen=True)
class BasisCall:
    """A basis function applied to a term: ``name[inner]`` or ``name[inner,param]``."""

    name: str
    inner: Term
    param: float | None

    def __post_init__(self) -> None:
        basis = get_basis(self.name)
        param = self.param
        if basis.default_param is None:
            if param is not None:
                raise TermSyntaxError(f"basis {self.name!r} takes no parameter")
        else:
            param = basis.default_param if param is None else float(param)
            if not math.isfinite(param) or param == 0:
                raise TermSyntaxError(f"basis parameter must be finite and non-zero, got {param!r}")
        object.__setattr__(self, "param", param)
        if self.inner.is_constant:
            raise TermSyntaxError(f"{self.name}[1] is a constant, not a regressor")

    @property
    def basis(self) -> BasisFunction:
        return get_basis(self.name)

    def __str__(self) -> str:
        if self.param is None or self.param == self.basis.default_param:
            return f"{self.name}[{self.inner}]"
        return f"{self.name}[{self.inner},{format_param(self.param)}]"

    def sort_key(self) -> tuple:
        first = min((signal_order_key(s) for s in self.inner.signals), default=0)
        return (1, first, self.inner.max_lag(), str(self))

    @property
    def signals(self) -> frozenset[str]:
        return self.inner.signals

    def max_lag(self, signal: str | None = None) -> int:
        return self.inner.max_lag(signal)


Atom = Lagged | BasisCall


class Term:
    """A NARMAX regressor: a product of atoms raised to powers (the constant is the empty product).

    Parameters
    ----------
    factors : iterable of (atom, power)
        Atoms (:class:`Lagged` or :class:`BasisCall`) with integer powers >= 1.  Repeated atoms
        are merged and the factors are put into canonical order.

    Examples
    --------
    >>> Term.parse("z(n-3)^2 * u(n-1)")
    Term('u(n-1)*z(n-3)^2')
    >>> str(Term.lagged("u", 2))
    'u(n-2)'
    """

    __slots__ = ("factors", "_text", "_hash")

    def __init__(self, factors: Iterable[tuple[Atom, int]] = ()) -> None:
        merged: dict[Atom, int] = {}
        for atom, power in factors:
            if not isinstance(atom, Lagged | BasisCall):
                raise TermSyntaxError(f"not a term atom: {atom!r}")
            if int(power) != power or power < 1:
                raise TermSyntaxError(f"powers must be integers >= 1, got {power!r}")
            merged[atom] = merged.get(atom, 0) + int(power)
        self.factors: tuple[tuple[Atom, int], ...] = tuple(
            sorted(merged.items(), key=lambda item: item[0].sort_key())
        )
        parts = [str(a) if p == 1 else f"{a}^{p}" for a, p in self.factors]
        self._text = "*".join(parts) if parts else "1"
        self._hash = hash(self._text)

    # ---- construction
    @classmethod
    def constant(cls) -> Term:
        """The constant term ``1``."""
        return cls(())

    @classmethod
    def lagged(cls, signal: str, lag: int, power: int = 1) -> Term:
        """The term ``signal(n-lag)^power``."""
        return cls(((Lagged(signal, lag), power),))

    @classmethod
    def parse(cls, text: str) -> Term:
        """Parse canonical (or equivalent) term text, e.g. ``"u(n-1)^2*z(n-2)"`` or ``"tanh[u(n),0.3]"``.

        Raises
        ------
        TermSyntaxError
            If the text is not a valid term.
        """
        if not isinstance(text, str):
            raise TermSyntaxError(f"term text must be a string, got {type(text).__name__}")
        parser = _Parser(text)
        term = parser.parse_term()
        parser.expect_end()
        return term

    def __mul__(self, other: Term) -> Term:
        return Term(self.factors + other.factors)

    def apply(self, basis: str, param: float | None = None) -> Term:
        """This term wrapped in a basis function: ``basis[self,param]``."""
        return Term(((BasisCall(basis, self, param), 1),))

    # ---- properties
    @property
    def is_constant(self) -> bool:
        """True for the constant term ``1``."""
        return not self.factors

    @property
    def signals(self) -> frozenset[str]:
        """All signal names the term depends on."""
        out: frozenset[str] = frozenset()
        for atom, _ in self.factors:
            out = out | atom.signals
        return out

    def involves(self, signal: str) -> bool:
        """True if the term depends on ``signal`` (``"z"``, ``"e"``, ``"u1"`` …)."""
        return signal in self.signals

    def max_lag(self, signal: str | None = None) -> int:
        """Largest lag of ``signal`` (or of any signal) in the term; 0 for the constant, -1 if absent."""
        lags = [a.max_lag(signal) for a, _ in self.factors]
        if not lags:
            return 0 if signal is None else -1
        return max(lags)

    @property
    def degree(self) -> int:
        """Total polynomial degree (a basis call counts as degree one per power)."""
        return sum(p for _, p in self.factors)

    @property
    def is_noise(self) -> bool:
        """True if the term involves the error signal ``e``."""
        return self.involves("e")

    # ---- dunder
    def __str__(self) -> str:
        return self._text

    def __repr__(self) -> str:
        return f"Term({self._text!r})"

    def __hash__(self) -> int:
        return self._hash

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Term) and other._text == self._text

    def __lt__(self, other: Term) -> bool:
        return self.sort_key() < other.sort_key()

    def sort_key(self) -> tuple:
        """Key ordering terms: constant, then by degree, then by their factors."""
        return (self.degree, tuple(a.sort_key() + (p,) for a, p in self.factors))

    def latex(self) -> str:
        """LaTeX rendering, e.g. ``u^{2}(n-1)\\,z(n-3)`` or ``\\tanh[u(n),0.3]``."""
        if self.is_constant:
            return "1"
        parts = []
        for atom, power in self.factors:
            if isinstance(atom, Lagged):
                arg = "n" if atom.lag == 0 else f"n-{atom.lag}"
                parts.append(f"{atom.signal}^{{{power}}}({arg})" if power > 1 else f"{atom.signal}({arg})")
            else:
                name = f"\\{atom.name}" if atom.name == "tanh" else f"\\mathrm{{{atom.name}}}"
                inner = atom.inner.latex()
                p = atom.param
                body = f"{name}[{inner}]" if p is None or p == atom.basis.default_param else (
                    f"{name}[{inner},{format_param(p)}]"
                )
                parts.append(f"{body}^{{{power}}}" if power > 1 else body)
        return "\\,".join(parts)


def parse_terms(texts: Iterable[str | Term]) -> list[Term]:
    """Parse several terms; raises :class:`~narmax.errors.DuplicateTermError` on repeats.

    Parameters
    ----------
    texts : iterable of str or Term
        Term texts (or terms, passed through).

    Returns
    -------
    list of Term
    """
    from .errors import DuplicateTermError

    out: list[Term] = []
    seen: set[Term] = set()
    for t in texts:
        term = t if isinstance(t, Term) else Term.parse(t)
        if term in seen:
            raise DuplicateTermError(f"duplicate term {str(term)!r}")
        seen.add(term)
        out.append(term)
    return out


# --------------------------------------------------------------------------- parser

_TOKEN = re.compile(
    r"\s*(?:(?P<num>[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)"
    r"|(?P<name>[A-Za-z_][A-Za-z0-9_]*)|(?P<op>[()\[\]*^,+-]))"
)


class _Parser:
    """Recursive-descent parser of term text."""

    def __init__(self, text: str) -> None:
        self.text = text
        self.tokens: list[tuple[str, str, int]] = []
        pos = 0
        stripped = text.rstrip()
        while pos < len(stripped):
            m = _TOKEN.match(stripped, pos)
            if not m or m.end() == pos:
                raise TermSyntaxError(f"malformed term {text!r}: unexpected character at position {pos}")
            kind = m.lastgroup or ""
            self.tokens.append((kind, m.group(kind), m.start(kind)))
            pos = m.end()
        self.i = 0
        self.depth = 0

    def _fail(self, what: str) -> TermSyntaxError:
        where = self.tokens[self.i][2] if self.i < len(self.tokens) else len(self.text)
        return TermSyntaxError(f"malformed term {self.text!r}: {what} at position {where}")

    def peek(self) -> tuple[str, str, int] | None:
        return self.tokens[self.i] if self.i < len(self.tokens) else None

    def take(self, value: str | None = None, kind: str | None = None) -> str:
        tok = self.peek()
        if tok is None or (value is not None and tok[1] != value) or (kind is not None and tok[0] != kind):
            raise self._fail(f"expected {value or kind}")
        self.i += 1
        return tok[1]

    def expect_end(self) -> None:
        if self.peek() is not None:
            raise self._fail("unexpected text")

    def parse_term(self) -> Term:
        tok = self.peek()
        if tok is None:
            raise self._fail("empty term")
        if tok[0] == "num" and tok[1] in ("1", "1.0"):
            self.i += 1
            return Term.constant()
        factors = [self.parse_factor()]
        while (t := self.peek()) is not None and t[1] == "*":
            self.i += 1
            factors.append(self.parse_factor())
        return Term(factors)

    def parse_factor(self) -> tuple[Atom, int]:
        atom = self.parse_atom()
        power = 1
        if (t := self.peek()) is not None and t[1] == "^":
            self.i += 1
            text = self.take(kind="num")
            if not text.isdigit() or int(text) < 1:
                raise self._fail("power must be a positive integer")
            if len(text) > 6:
                raise self._fail("power is larger than 999999")
            power = int(text)
        return atom, power

    def parse_atom(self) -> Atom:
        name = self.take(kind="name")
        nxt = self.peek()
        if nxt is not None and nxt[1] == "(":
            if not _SIGNAL_RE.match(name):
                raise self._fail(f"unknown signal {name!r}")
            self.take("(")
            if self.take(kind="name") != "n":
                raise self._fail("expected n")
            lag = 0
            if (t := self.peek()) is not None and t[1] == "-":
                self.i += 1
                text = self.take(kind="num")
                if not text.isdigit():
                    raise self._fail("lag must be a non-negative integer")
                if len(text) > 9:
                    raise self._fail("lag is larger than 999999999")
                lag = int(text)
            self.take(")")
            return Lagged(name, lag)
        if nxt is not None and nxt[1] == "[":
            get_basis(name)
            self.take("[")
            self.depth += 1
            if self.depth > MAX_NESTING:
                raise self._fail(f"basis functions nested more than {MAX_NESTING} deep")
            inner = self.parse_term()
            self.depth -= 1
            param = None
            if (t := self.peek()) is not None and t[1] == ",":
                self.i += 1
                sign = -1.0 if (t2 := self.peek()) is not None and t2[1] == "-" and self.take("-") else 1.0
                param = sign * float(self.take(kind="num"))
            self.take("]")
            return BasisCall(name, inner, param)
        raise self._fail(f"expected '(' or '[' after {name!r}")
