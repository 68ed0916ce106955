"""Straight-line programs: a runtime law's arithmetic as a list of assignments on named scalars.

One description of what a law computes in a controller period, printed two ways that perform the same
floating-point operations in the same order:

- as Python source on floats (:func:`python_function`): the fast path of the sampled loop
  (:meth:`~flightsmc.smc.laws.Controller.list_stepper`), where m, p and the law's state are a handful
  and numpy's per-call overhead (≈1 µs a call) costs more than the arithmetic;
- as JSBSim ``<fcs_function>`` components (:mod:`flightsmc.flight.jsbsim_export`), one per assignment.

Expressions (:data:`Expr`) are a variable name, a float constant, or one of the nodes below. Their
evaluation order is that of JSBSim's functions: ``<difference>`` and ``<product>`` fold left to right, so a
Python ``a + b - c`` and ``<difference>a -b c</difference>`` round identically (the export writes a :class:`Lin`
as a ``<difference>``, cheaper in JSBSim 1.3 than ``<sum>``; negation is exact); a :class:`Lin` term ``coef * expr``
evaluates ``expr`` first. The matrices of a law enter as literals (``repr`` of the float: parsed back
exactly), entries below :data:`PRUNE` of their matrix's largest one dropped (round-off of structural
zeros, such as the off-diagonal of (FCB)⁻¹ = I under F2 = B2⁻¹): fewer terms, the same sums to double
precision.

A law that offers a straight-line form has ``stage(prog, y, x, tag, *, control=True) -> (u, s, x_dot)``:
its control, switching function and state derivative at (y, x) as expressions, the assignments they need
appended to ``prog`` under names starting with ``tag`` (with ``control=False`` only x_dot is wanted: a law
may then return empty u and s and fold its control into x_dot). A law with a ``clipped`` hook also has
``clipped_stage(prog, x, excess, dt)``: its state after the hook. :func:`period_program` builds the period
the runners step (:meth:`~flightsmc.smc.laws.Controller.step`): u and s from the sampled y, then the state
advanced by the two-stage Heun step with y held; :func:`clipped_program` the hook.
"""

from __future__ import annotations

import functools
import keyword
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import DesignError

__all__ = ["PRUNE", "Expr", "Lin", "Prod", "Quot", "Sqrt", "Max", "IfLe", "Program", "pruned", "period_program",
           "clipped_program", "python_function", "python_expr", "has_stage", "names_in", "inlined"]

#: Matrix entries at or below this fraction of the matrix's largest are written as structural zeros.
PRUNE = 1e-13


@dataclass(frozen=True)
class Lin:
    """``Σ coef * expr (+ const)``: zero coefficients dropped, unit ones written without a product."""

    terms: tuple[tuple[float, Expr], ...]
    const: float = 0.0


@dataclass(frozen=True)
class Prod:
    """Product of the factors, left to right."""

    factors: tuple[Expr, ...]


@dataclass(frozen=True)
class Quot:
    """num / den."""

    num: Expr
    den: Expr


@dataclass(frozen=True)
class Sqrt:
    """√arg (arg >= 0)."""

    arg: Expr


@dataclass(frozen=True)
class Max:
    """The largest of the arguments (the first of equal ones)."""

    args: tuple[Expr, ...]


@dataclass(frozen=True)
class IfLe:
    """``then`` if a <= b, else ``other`` (only the branch taken is evaluated)."""

    a: Expr
    b: Expr
    then: Expr
    other: Expr


Expr = str | float | Lin | Prod | Quot | Sqrt | Max | IfLe


def pruned(M: Any) -> np.ndarray:
    """M as floats with entries at or below :data:`PRUNE` of its largest set to 0."""
    M = np.array(M, dtype=float)
    big = float(np.max(np.abs(M))) if M.size else 0.0
    M[np.abs(M) <= PRUNE * big] = 0.0
    return M


def _is_const(e: Expr) -> bool:
    return isinstance(e, float)


@dataclass
class Program:
    """Assignments ``name = expr`` in execution order, built through the helpers below (which fold
    constants and skip assignments that would only copy a name)."""

    assignments: list[tuple[str, Expr]] = field(default_factory=list)
    _used: set[str] = field(default_factory=set, repr=False)

    def let(self, name: str, expr: Expr) -> Expr:
        """``name = expr``; returns what later expressions should refer to (a constant or a name is
        returned as is, without an assignment)."""
        if isinstance(expr, (str, float)):
            return expr
        if not name.isidentifier() or keyword.iskeyword(name) or name in _RESERVED or name in self._used:
            raise DesignError(f"internal error: straight-line variable {name!r} is not a fresh identifier")
        self._used.add(name)
        self.assignments.append((name, expr))
        return name

    @staticmethod
    def lin(terms: Iterable[tuple[float, Expr]], const: float = 0.0) -> Expr:
        """:class:`Lin` with zero coefficients dropped and constant terms folded into ``const``; a
        lone unit term is returned as is, no terms as the constant."""
        kept: list[tuple[float, Expr]] = []
        const = float(const)
        for coef, e in terms:
            coef = float(coef)
            if coef == 0.0:
                continue
            if _is_const(e):
                const = const + (e if coef == 1.0 else coef * e)
                continue
            kept.append((coef, e))
        if not kept:
            return const
        if len(kept) == 1 and kept[0][0] == 1.0 and const == 0.0:
            return kept[0][1]
        return Lin(tuple(kept), const)

    def affine(self, prefix: str, blocks: Sequence[tuple[Any, Sequence[Expr]]], const: float = 0.0) -> list[Expr]:
        """``prefix<i> = Σ_blocks Σ_j M[i, j] x[j] (+ const)`` row by row, each block's matrix M
        :func:`pruned` on its own: ``[(M1, x1), (M2, x2)]`` is M1 x1 + M2 x2."""
        mats = []
        for M, x in blocks:
            M = pruned(np.atleast_2d(np.asarray(M, dtype=float)) if np.size(M) else np.zeros((0, len(x))))
            if M.ndim != 2 or M.shape[1] != len(x):
                raise DesignError(f"internal error: a {M.shape} matrix times {len(x)} values")
            mats.append((M, list(x)))
        rows = {M.shape[0] for M, x in mats if len(x)} or {mats[0][0].shape[0]}
        if len(rows) != 1:
            raise DesignError(f"internal error: blocks with {sorted(rows)} rows")
        out = []
        for i in range(rows.pop()):
            terms = [(M[i, j], xj) for M, x in mats if len(x) for j, xj in enumerate(x)]
            out.append(self.let(f"{prefix}{i}", self.lin(terms, const)))
        return out

    @staticmethod
    def quot(num: Expr, den: Expr) -> Expr:
        """num / den, folded when both are constants."""
        return num / den if _is_const(num) and _is_const(den) else Quot(num, den)

    def norm(self, name: str, x: Sequence[Expr]) -> Expr:
        """``name = sqrt(Σ x_i x_i)`` (constant zeros left out)."""
        squares = tuple((1.0, Prod((v, v))) for v in x if not (_is_const(v) and v == 0.0))
        return self.let(name, Sqrt(Lin(squares))) if squares else 0.0

    def live(self, outputs: Iterable[Expr]) -> list[tuple[str, Expr]]:
        """The assignments ``outputs`` need, in order (one backward pass: each name is assigned once,
        before its uses)."""
        need: set[str] = set()
        for e in outputs:
            _mark(e, need)
        kept = []
        for name, e in reversed(self.assignments):
            if name in need:
                kept.append((name, e))
                _mark(e, need)
        return kept[::-1]


_RESERVED = {"sqrt", "max"}


def _children(e: Expr) -> tuple[Expr, ...]:
    if isinstance(e, Lin):
        return tuple(t for _, t in e.terms)
    if isinstance(e, Prod):
        return e.factors
    if isinstance(e, Quot):
        return (e.num, e.den)
    if isinstance(e, Sqrt):
        return (e.arg,)
    if isinstance(e, Max):
        return e.args
    if isinstance(e, IfLe):
        return (e.a, e.b, e.then, e.other)
    return ()


def inlined(assignments: Sequence[tuple[str, Expr]], keep: Iterable[Expr]) -> list[tuple[str, Expr]]:
    """``assignments`` with every name read exactly once, and not in ``keep`` (the names read outside them),
    substituted into its one reader: the same expression trees, hence the same operations, in fewer
    assignments (a JSBSim component each)."""
    uses: dict[str, int] = {}
    for e in [*keep, *(e for _, e in assignments)]:
        for name in _reads(e):
            uses[name] = uses.get(name, 0) + 1
    kept_names = set().union(*(names_in(e) for e in keep)) if keep else set()
    subst: dict[str, Expr] = {}
    out = []
    for name, e in assignments:
        e = _substituted(e, subst)
        if uses.get(name, 0) == 1 and name not in kept_names:
            subst[name] = e
        else:
            out.append((name, e))
    return out


def _reads(e: Expr) -> list[str]:
    """Every name ``e`` reads, once per read."""
    found, stack = [], [e]
    while stack:
        e = stack.pop()
        if isinstance(e, str):
            found.append(e)
        else:
            stack.extend(_children(e))
    return found


def _substituted(e: Expr, subst: Mapping[str, Expr]) -> Expr:
    if isinstance(e, str):
        return subst.get(e, e)
    if isinstance(e, float) or not subst:
        return e
    if isinstance(e, Lin):
        return Lin(tuple((c, _substituted(t, subst)) for c, t in e.terms), e.const)
    if isinstance(e, Prod):
        return Prod(tuple(_substituted(f, subst) for f in e.factors))
    if isinstance(e, Quot):
        return Quot(_substituted(e.num, subst), _substituted(e.den, subst))
    if isinstance(e, Sqrt):
        return Sqrt(_substituted(e.arg, subst))
    if isinstance(e, Max):
        return Max(tuple(_substituted(a, subst) for a in e.args))
    if isinstance(e, IfLe):
        return IfLe(*(_substituted(v, subst) for v in (e.a, e.b, e.then, e.other)))
    raise DesignError(f"internal error: not a straight-line expression: {e!r}")  # pragma: no cover


def names_in(e: Expr) -> set[str]:
    """The variable names expression ``e`` reads."""
    found: set[str] = set()
    _mark(e, found)
    return found


def _mark(e: Expr, names: set[str]) -> None:
    """Adds the names ``e`` refers to to ``names``."""
    stack = [e]
    while stack:
        e = stack.pop()
        if isinstance(e, str):
            names.add(e)
        else:
            stack.extend(_children(e))


def has_stage(law: Any) -> bool:
    """True when ``law`` (and, for a wrapper, its inner law) offers the straight-line ``stage``."""
    probe = getattr(law, "has_stage", None)
    if probe is not None:
        return bool(probe())
    return getattr(law, "stage", None) is not None and getattr(law, "discrete_step", None) is None


def period_program(law: Any, dt: float, y: Sequence[str], x: Sequence[str]) -> tuple[Program, list[Expr], list[Expr],
                                                                               list[Expr]]:
    """The period :meth:`~flightsmc.smc.laws.Controller.step` applies, as a straight-line program.

    u and s from (y, x) (stage ``a``), then with y held k1 = ẋ(y, x), k2 = ẋ(y, x + dt k1) (stage ``b``)
    and x⁺ = x + (dt/2)(k1 + k2): the two-stage Heun step.

    Returns
    -------
    program, u, s, x_next : Program and lists of Expr
    """
    prog = Program()
    u, s, k1 = law.stage(prog, list(y), list(x), "a")
    x_next: list[Expr] = []
    if len(x):
        xs = [prog.let(f"xs{i}", prog.lin([(1.0, xi), (dt, ki)])) for i, (xi, ki) in enumerate(zip(x, k1, strict=True))]
        _, _, k2 = law.stage(prog, list(y), xs, "b", control=False)
        half = 0.5 * dt
        x_next = [prog.let(f"xn{i}", prog.lin([(1.0, xi), (half, prog.lin([(1.0, a), (1.0, b)]))]))
                  for i, (xi, a, b) in enumerate(zip(x, k1, k2, strict=True))]
    return prog, list(u), list(s), x_next


def clipped_program(law: Any, dt: float, x: Sequence[str], excess: Sequence[str]) -> tuple[Program, list[Expr]] | None:
    """The law's ``clipped`` hook (its state after a period in which ``excess``, demanded minus applied
    input, was not applied) as a straight-line program, or None for a law without the hook."""
    if getattr(law, "clipped", None) is None:
        return None
    prog = Program()
    return prog, list(law.clipped_stage(prog, list(x), list(excess), dt))


def python_expr(e: Expr) -> str:
    """Python source of ``e`` (same operations, same order as the JSBSim function of it)."""
    if isinstance(e, str):
        return e
    if isinstance(e, float):
        return repr(e)
    if isinstance(e, Lin):
        parts = []
        for coef, t in e.terms:
            src = python_expr(t)
            if not isinstance(t, str):
                src = f"({src})"
            if coef == 1.0:
                parts.append(("+", src))
            elif coef == -1.0:
                parts.append(("-", src))
            else:
                parts.append(("+", f"{coef!r} * {src}"))
        if e.const != 0.0:
            parts.append(("+", repr(e.const)))
        first_sign, first = parts[0]
        text = first if first_sign == "+" else f"-{first}"
        for sign, src in parts[1:]:
            text += f" {sign} {src}"
        return text
    if isinstance(e, Prod):
        return " * ".join(f"({python_expr(f)})" if not isinstance(f, (str, float)) else python_expr(f)
                          for f in e.factors)
    if isinstance(e, Quot):
        return f"({python_expr(e.num)}) / ({python_expr(e.den)})"
    if isinstance(e, Sqrt):
        return f"sqrt({python_expr(e.arg)})"
    if isinstance(e, Max):
        return "max(" + ", ".join(python_expr(a) for a in e.args) + ")"
    if isinstance(e, IfLe):
        return (f"(({python_expr(e.then)}) if ({python_expr(e.a)}) <= ({python_expr(e.b)}) "
                f"else ({python_expr(e.other)}))")
    raise DesignError(f"internal error: not a straight-line expression: {e!r}")


def python_function(prog: Program, args: Sequence[Sequence[str]], returns: Sequence[Sequence[Expr]],
                    *, name: str = "law") -> Callable[..., Any]:
    """``prog`` as a Python function of lists: ``f(*args) -> tuple of lists`` (one list per ``returns``
    entry; a single entry is returned as that list itself when ``returns`` has one entry)."""
    lines = [f"def {name}({', '.join(f'a{i}' for i in range(len(args)))}):"]
    for i, names in enumerate(args):
        if names:
            lines.append(f"    {', '.join(names)}, = a{i}")
    outputs = [e for r in returns for e in r]
    lines += [f"    {target} = {python_expr(e)}" for target, e in inlined(prog.live(outputs), outputs)]
    outs = ["[" + ", ".join(python_expr(e) for e in r) + "]" for r in returns]
    lines.append("    return " + (outs[0] if len(outs) == 1 else ", ".join(outs)))
    return _compiled("\n".join(lines), name)


@functools.lru_cache(maxsize=64)
def _compiled(source: str, name: str) -> Callable[..., Any]:
    """The function ``name`` defined by ``source`` (compiled once per source: every flight of a design
    builds the same program, and the functions hold no state)."""
    namespace: dict[str, Any] = {"sqrt": math.sqrt, "max": max}
    exec(source, namespace)  # noqa: S102 - source built by python_function from float literals and fixed names
    return namespace[name]
