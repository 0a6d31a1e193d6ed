"""Objectives and constraints of ``satform tune``: small arithmetic expressions over a run's
summary metrics and the scenario's keys.

Grammar (a safe subset of Python's, evaluated without ``eval``):

* numbers; names — a metric (``settling_time_s``, ``delta_v_m_s``: a list metric is an array)
  or a dotted scenario key (``controller.k_q``, ``shapers.1.margin_m``, list entries numbered
  from 1 as in ``--set``); a name is looked up in the metrics first;
* ``+ - * / **``, unary ``-``, parentheses;
* functions: ``sqrt abs log log10 exp`` (element-wise), ``min max`` (of one array, or
  element-wise of several), ``sum mean``;
* a constraint is one comparison ``A <= B``, ``A < B``, ``A >= B`` or ``A > B``. Its
  *violation* is ``A − B`` for ``<``/``<=`` and ``B − A`` for ``>``/``>=``: ≤ 0 where it holds
  (what optuna's ``constraints_func`` expects).

A metric that is null in a run (e.g. ``settling_time_s`` of a run that never settled) makes the
expression null (:data:`None`).
"""

from __future__ import annotations

import ast
import difflib
import math
import operator
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

__all__ = ["ExpressionError", "Expression", "Constraint", "parse_objective", "parse_constraint", "unflatten"]


class ExpressionError(ValueError):
    """An objective or constraint that cannot be read; the message quotes it and says why."""


_NAME = re.compile(r"[A-Za-z_]\w*(?:\.\w+)*")
_FUNCTIONS: dict[str, Callable] = {
    "sqrt": np.sqrt, "abs": np.abs, "log": np.log, "log10": np.log10, "exp": np.exp,
    "sum": np.sum, "mean": np.mean,
    "min": lambda *a: np.min(a[0]) if len(a) == 1 else np.minimum.reduce(np.broadcast_arrays(*a)),
    "max": lambda *a: np.max(a[0]) if len(a) == 1 else np.maximum.reduce(np.broadcast_arrays(*a)),
}
_BINARY = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv,
           ast.Pow: operator.pow}
_SENSE = {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">="}


def unflatten(row: Mapping) -> dict:
    """A campaign table row's metrics with list metrics rebuilt: ``delta_v_m_s.1``, ``.2``, … →
    ``delta_v_m_s`` = array (the row keeps its flat columns too)."""
    out = dict(row)
    groups: dict[str, list[tuple[int, object]]] = {}
    for key, value in row.items():
        head, dot, tail = str(key).rpartition(".")
        if dot and tail.isdigit() and head:
            groups.setdefault(head, []).append((int(tail), value))
    for head, items in groups.items():
        if head not in out:
            values = [v for _, v in sorted(items)]
            out[head] = None if any(_missing(v) for v in values) else np.array(values, dtype=float)
    return out


def _missing(value) -> bool:
    return value is None or (isinstance(value, float) and math.isnan(value))


@dataclass(frozen=True)
class Expression:
    """An arithmetic expression (see the module docstring); ``text`` as the user wrote it."""

    text: str
    tree: ast.expr
    names: tuple[str, ...]  # the dotted names, in the placeholders' order (``_n0``, ``_n1``, …)
    what: str = "--objective"  # the option it came from, for messages

    def value(self, metrics: Mapping, keys: Callable[[str], object]) -> float | None:
        """The expression's value for one run: ``metrics`` (name → value) first, then
        ``keys(dotted)`` (a scenario key's value; raises KeyError when there is none).
        None when a metric it reads is null, or when the value is not finite (log(−1), x/0).
        Every name is checked, and the result must be one number, even when a metric is null."""
        values, null = {}, False
        for i, name in enumerate(self.names):
            if name in metrics:
                v = metrics[name]
                if _missing(v):
                    null, v = True, np.nan  # stands in for the arity check (a null list metric passes as one)
            else:
                try:
                    v = keys(name)
                except KeyError:
                    raise ExpressionError(self._unknown(name, metrics)) from None
            values[f"_n{i}"] = v
        try:
            with np.errstate(all="ignore"):
                out = _evaluate(self.tree, values, self.text)
        except (TypeError, ValueError) as err:
            raise ExpressionError(f"{self.what} {self.text!r}: {err}") from None
        out = np.asarray(out, dtype=float)
        if out.size != 1:
            raise ExpressionError(f"{self.what} {self.text!r}: gives {out.size} values (a list metric needs min, max, "
                                  "sum or mean around it)")
        value = float(out.reshape(()))
        return None if null or not math.isfinite(value) else value

    def _unknown(self, name: str, metrics: Mapping) -> str:
        known = sorted(_public(metrics))
        close = difflib.get_close_matches(name, known, n=1, cutoff=0.6)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        return (f"{self.what} {self.text!r}: {name!r} is neither a metric of the run nor a key of the scenario{hint} "
                f"(metrics: {', '.join(known)})")


def _public(metrics: Mapping) -> list[str]:
    return [k for k in metrics if not re.search(r"\.\d+$", str(k)) and k not in ("run", "seed", "error")]


@dataclass(frozen=True)
class Constraint:
    """``left SENSE right``; :meth:`violation` is ≤ 0 where it holds."""

    text: str
    left: Expression
    sense: str
    right: Expression

    @property
    def names(self) -> tuple[str, ...]:
        return self.left.names + self.right.names

    def violation(self, metrics: Mapping, keys: Callable[[str], object]) -> float | None:
        a, b = self.left.value(metrics, keys), self.right.value(metrics, keys)
        if a is None or b is None:
            return None
        return a - b if self.sense in ("<", "<=") else b - a


def _placeholders(text: str) -> tuple[str, tuple[str, ...]]:
    """``text`` with every dotted name that is not a function call replaced by ``_n{i}``."""
    names: list[str] = []
    parts, last = [], 0
    for m in _NAME.finditer(text):
        if m.start() > 0 and (text[m.start() - 1].isdigit() or text[m.start() - 1] == "."):
            continue  # the exponent of a number such as 1e-3 or a decimal part
        following = text[m.end():].lstrip()
        if m.group() in _FUNCTIONS and following.startswith("("):
            continue
        if m.group() in names:
            index = names.index(m.group())
        else:
            index = len(names)
            names.append(m.group())
        parts.append(text[last:m.start()] + f"_n{index}")
        last = m.end()
    parts.append(text[last:])
    return "".join(parts), tuple(names)


def _parse(text: str, what: str) -> ast.expr:
    if not text.strip():
        raise ExpressionError(f"{what}: empty")
    source, _ = _placeholders(text)
    try:
        tree = ast.parse(source.strip(), mode="eval").body
    except SyntaxError as err:
        raise ExpressionError(f"{what} {text!r}: not an expression ({err.msg})") from None
    _check(tree, text, what)
    return tree


def _check(node: ast.AST, text: str, what: str) -> None:
    """Refuse everything but numbers, placeholders, arithmetic, comparisons and known functions."""
    allowed = (ast.Constant, ast.Name, ast.BinOp, ast.UnaryOp, ast.Call, ast.Compare, ast.Load, ast.USub, ast.UAdd,
               *_BINARY, *_SENSE)
    for sub in ast.walk(node):
        if isinstance(sub, ast.cmpop) and not isinstance(sub, tuple(_SENSE)):
            raise ExpressionError(f"{what} {text!r}: only <=, <, >= and > compare (a tuned value never equals "
                                  "a bound exactly)")
        if not isinstance(sub, allowed):
            raise ExpressionError(f"{what} {text!r}: {type(sub).__name__} is not allowed (numbers, metric and key "
                                  f"names, + - * / **, comparisons and {', '.join(_FUNCTIONS)})")
        if isinstance(sub, ast.Constant) and not isinstance(sub.value, (int, float)):
            raise ExpressionError(f"{what} {text!r}: {sub.value!r} is not a number")
        if isinstance(sub, ast.Call) and (not isinstance(sub.func, ast.Name) or sub.func.id not in _FUNCTIONS
                                          or sub.keywords or not sub.args):
            raise ExpressionError(f"{what} {text!r}: only {', '.join(_FUNCTIONS)} can be called, with arguments")
        if isinstance(sub, ast.Call) and sub.func.id not in ("min", "max") and len(sub.args) != 1:
            raise ExpressionError(f"{what} {text!r}: {sub.func.id} takes one argument, got {len(sub.args)}")


def _evaluate(node: ast.expr, values: dict, text: str):
    if isinstance(node, ast.Constant):
        return float(node.value)
    if isinstance(node, ast.Name):
        v = values[node.id]
        if isinstance(v, bool) or not isinstance(v, (int, float, list, tuple, np.ndarray, np.number)):
            raise ValueError(f"{v!r} is not a number")
        return np.asarray(v, dtype=float)
    if isinstance(node, ast.UnaryOp):
        v = _evaluate(node.operand, values, text)
        return -v if isinstance(node.op, ast.USub) else v
    if isinstance(node, ast.BinOp):
        return _BINARY[type(node.op)](_evaluate(node.left, values, text), _evaluate(node.right, values, text))
    if isinstance(node, ast.Call):
        return _FUNCTIONS[node.func.id](*[_evaluate(a, values, text) for a in node.args])
    raise ValueError("a comparison inside an expression")  # Compare: only at a constraint's top


def parse_objective(text: str) -> tuple[str, Expression]:
    """``[min:|max:]EXPR`` → (direction, expression); the default direction is ``minimize``."""
    direction, body = "minimize", text.strip()
    for prefix, name in (("min:", "minimize"), ("max:", "maximize")):
        if body.startswith(prefix):
            direction, body = name, body[len(prefix):].strip()
            break
    if body.startswith(("min:", "max:")):
        raise ExpressionError(f"--objective {text!r}: give one direction, min: or max:")
    tree = _parse(body, "--objective")
    if isinstance(tree, ast.Compare):
        raise ExpressionError(f"--objective {text!r}: a comparison; put it in a --constraint")
    return direction, Expression(body.strip(), tree, _placeholders(body)[1], "--objective")


def parse_constraint(text: str) -> Constraint:
    """``A <= B`` (or ``<``, ``>=``, ``>``) → :class:`Constraint`."""
    tree = _parse(text, "--constraint")
    if not isinstance(tree, ast.Compare) or len(tree.ops) != 1 or type(tree.ops[0]) not in _SENSE:
        raise ExpressionError(f"--constraint {text!r}: must be one comparison A <= B, A < B, A >= B or A > B")
    names = _placeholders(text)[1]
    for side in (tree.left, tree.comparators[0]):
        for sub in ast.walk(side):
            if isinstance(sub, ast.Compare):
                raise ExpressionError(f"--constraint {text!r}: one comparison only")
    left = Expression(text.strip(), tree.left, names, "--constraint")
    right = Expression(text.strip(), tree.comparators[0], names, "--constraint")
    return Constraint(text.strip(), left, _SENSE[type(tree.ops[0])], right)
