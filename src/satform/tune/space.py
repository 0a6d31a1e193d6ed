"""The search space of ``satform tune``: ``--param KEY=LOW:HIGH[:log|:int]`` or ``KEY=[A, B, …]``."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass

import tomli_w

__all__ = ["Param", "parse_param", "toml_value"]

PARAM_SYNTAX = "KEY=LOW:HIGH, KEY=LOW:HIGH:log, KEY=LOW:HIGH:int or KEY=[A, B, ...]"


class ParamError(ValueError):
    """A ``--param`` that cannot be read; the message names it and the rule."""


@dataclass(frozen=True)
class Param:
    """One searched scenario key: a float range (uniform or ``log``), an integer range, or choices."""

    key: str
    low: float | None = None
    high: float | None = None
    scale: str = "linear"  # "linear", "log" or "int"
    choices: tuple = ()

    def distribution(self):
        """The optuna distribution this parameter is sampled from."""
        from optuna.distributions import (
            CategoricalDistribution,
            FloatDistribution,
            IntDistribution,
        )
        if self.choices:
            return CategoricalDistribution(list(self.choices))
        if self.scale == "int":
            return IntDistribution(int(self.low), int(self.high))
        return FloatDistribution(self.low, self.high, log=self.scale == "log")

    def describe(self) -> str:
        if self.choices:
            return f"{self.key} ∈ {list(self.choices)}"
        return f"{self.key} ∈ [{self.low:g}, {self.high:g}]" + ("" if self.scale == "linear" else f" ({self.scale})")


def _number(text: str, where: str) -> float:
    from ..campaign_sweep import _number as finite_number
    try:
        return finite_number(text, where)
    except ValueError as err:
        raise ParamError(str(err)) from None


def parse_param(item: str) -> Param:
    """``KEY=LOW:HIGH[:log|:int]`` or ``KEY=[A, B, ...]`` → :class:`Param`."""
    where = f"--param {item!r}"
    if "=" not in item:
        raise ParamError(f"{where}: expected {PARAM_SYNTAX}")
    key, raw = (s.strip() for s in item.split("=", 1))
    if not key or any(not part for part in key.split(".")):
        raise ParamError(f"{where}: the key is empty or has an empty part")
    if raw.startswith("["):
        try:
            choices = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError as err:
            raise ParamError(f"{where}: the choices are not a TOML list ({err})") from None
        if len(choices) < 2:
            raise ParamError(f"{where}: give at least two choices")
        if len(set(map(repr, choices))) < len(choices):
            raise ParamError(f"{where}: a choice is given more than once")
        if any(isinstance(c, (list, dict)) for c in choices):
            raise ParamError(f"{where}: choices must be numbers, strings or booleans")
        return Param(key, choices=tuple(choices))
    parts = raw.split(":")
    if len(parts) not in (2, 3):
        raise ParamError(f"{where}: expected {PARAM_SYNTAX}")
    scale = parts[2].strip() if len(parts) == 3 else "linear"
    if scale not in ("linear", "log", "int"):
        raise ParamError(f"{where}: the third field is {scale!r}; it may be 'log' or 'int' (or absent: linear)")
    low, high = _number(parts[0].strip(), where), _number(parts[1].strip(), where)
    if not low < high:
        raise ParamError(f"{where}: LOW must be < HIGH, got {low:g} and {high:g}")
    if scale == "log" and low <= 0:
        raise ParamError(f"{where}: a log range needs LOW > 0, got {low:g}")
    if scale == "int" and (low != int(low) or high != int(high)):
        raise ParamError(f"{where}: an int range needs whole LOW and HIGH")
    return Param(key, low, high, scale)


def toml_value(value) -> str:
    """A value as the right-hand side of ``--set KEY=VALUE`` (TOML)."""
    return tomli_w.dumps({"v": value}).split("=", 1)[1].strip()
