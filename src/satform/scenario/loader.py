"""Finding, reading, overriding and validating scenario files."""

from __future__ import annotations

import difflib
import tomllib
from importlib import resources
from pathlib import Path

from pydantic import ValidationError

from .schema import Scenario

__all__ = ["ScenarioError", "builtin_names", "builtin_description", "scenario_text", "scenario_folder",
           "scenario_data", "load_scenario", "parse_override", "apply_overrides", "validate_scenario"]


class ScenarioError(ValueError):
    """Invalid scenario input; the message names the offending key and the rule."""


def _builtin_dir():
    return resources.files("satform.scenario") / "builtin"


def builtin_names() -> list[str]:
    """Names of the built-in scenarios, sorted."""
    return sorted(p.name[:-5] for p in _builtin_dir().iterdir() if p.name.endswith(".toml"))


def builtin_description(name: str) -> str:
    data = tomllib.loads(scenario_text(name))
    return str(data.get("description", "")).strip().splitlines()[0] if data.get("description") else ""


def _read_text(p: Path) -> str:
    """The text of a scenario file: UTF-8 (a byte-order mark allowed), never a binary file."""
    try:
        raw = p.read_bytes()
    except OSError as err:
        raise ScenarioError(f"scenario file {str(p)!r}: cannot be read ({err.strerror or err})") from None
    if b"\x00" in raw[:8192]:
        raise ScenarioError(f"scenario file {str(p)!r}: a binary file, not a TOML text file")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        raise ScenarioError(f"scenario file {str(p)!r}: not UTF-8 text (byte 0x{raw[err.start]:02x} at position "
                            f"{err.start}); save it as UTF-8") from None


def _resolve(name_or_path: str | Path) -> tuple[str, str]:
    """(text, origin) of a built-in name or a file path."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.is_file():
        if not p.is_file():
            what = "is a directory, not a file" if p.is_dir() else "does not exist"
            raise ScenarioError(f"scenario file {str(p)!r} {what}")
        return _read_text(p), str(p)
    name = str(name_or_path)
    if name in builtin_names():
        return (_builtin_dir() / f"{name}.toml").read_text(encoding="utf-8"), f"built-in {name}"
    close = _closest_builtins(name)
    hint = f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
    raise ScenarioError(f"no built-in scenario or file named {name!r}{hint} "
                        f"(built-in: {', '.join(builtin_names())})")


def _closest_builtins(name: str) -> list[str]:
    """The built-ins a mistyped ``name`` may mean: those it begins (``swarm``), else the closest
    spelling (difflib's ratio ≥ 0.6: ``vs-deep-spac``); none for an unrelated name."""
    names = builtin_names()
    starting = [n for n in names if n.startswith(name)] if len(name) >= 3 else []
    return starting[:2] if 0 < len(starting) <= 2 else difflib.get_close_matches(name, names, n=1, cutoff=0.6)


def scenario_text(name_or_path: str | Path) -> str:
    """The TOML text of a built-in scenario or a file, as a user can copy and edit it."""
    return _resolve(name_or_path)[0]


def parse_override(item: str) -> tuple[list[str], object]:
    """``"a.b=VALUE"`` → (["a", "b"], value); VALUE is read as a TOML value, else as a string."""
    if "=" not in item:
        raise ScenarioError(f"--set {item!r}: expected KEY=VALUE (e.g. duration_s=100)")
    key, raw = item.split("=", 1)
    key = key.strip()
    if not key:
        raise ScenarioError(f"--set {item!r}: empty key")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return key.split("."), value


def apply_overrides(data: dict, overrides: list[str]) -> dict:
    """Apply ``--set`` overrides to raw TOML data; list entries are numbered from 1
    (``satellites.2.mass_kg=10`` is the second satellite)."""
    for item in overrides:
        path, value = parse_override(item)
        node = data
        for i, part in enumerate(path[:-1]):
            node = _child(node, part, ".".join(path[: i + 1]), create=True, next_part=path[i + 1])
        last = path[-1]
        if not isinstance(node, (dict, list)):
            raise ScenarioError(f"--set {'.'.join(path)}: {path[-2]!r} is a value, not a table")
        if isinstance(node, list):
            idx = _index(node, last, ".".join(path))
            node[idx] = value
        else:
            node[last] = value
    return data


def _index(node: list, part: str, key: str) -> int:
    if not part.isdigit() or not 1 <= int(part) <= len(node):
        raise ScenarioError(f"--set {key}: {part!r} is not an entry number 1..{len(node)}")
    return int(part) - 1


def _child(node, part: str, key: str, create: bool, next_part: str | None = None):
    if isinstance(node, list):
        return node[_index(node, part, key)]
    if not isinstance(node, dict):
        raise ScenarioError(f"--set {key}: {part!r} is inside a value, not a table")
    if part not in node:
        if next_part is not None and next_part.isdigit():
            import difflib
            close = difflib.get_close_matches(part, [k for k, v in node.items() if isinstance(v, list)], n=1)
            hint = f"did you mean {close[0]!r}?" if close else f"give the whole list: --set '{part}=[...]'"
            raise ScenarioError(f"--set {key}: the scenario has no {part!r} list to take entry {next_part} from "
                                f"({hint})")
        node[part] = {}
    return node[part]


_SINGLE_TABLES = ("estimator", "network", "guidance", "controller", "actuators")
_LIST_TABLES = ("sensors", "shapers", "faults", "forces", "torques")
_BRANCHES = {"float": "a number", "int": "a whole number", "str": "a string", "bool": "true or false",
             "list[float]": "a list of numbers", "list[list[float]]": "a list of lists of numbers (a matrix)",
             "list[int]": "a list of whole numbers", "none": "nothing"}


def _is_branch(x) -> bool:
    """Whether a location part names a union branch (a type), not a key."""
    return isinstance(x, str) and (x in _BRANCHES or "[" in x or x.startswith(("function-", "literal", "lax-")))


def _location(loc: tuple) -> tuple[str, str | None, str | None]:
    """A dotted key from a pydantic location (list entries numbered from 1), leaving out the
    component type pydantic puts after a component table and the union branches of a value;
    and that component type and table, if any."""
    parts, tag, table = [], None, None
    for i, x in enumerate(loc):
        if isinstance(x, int):
            parts.append(str(x + 1))
            continue
        prev = loc[i - 1] if i else None
        after_table = prev in _SINGLE_TABLES or (isinstance(prev, int) and i >= 2 and loc[i - 2] in _LIST_TABLES)
        if after_table and tag is None and _known_type(x):
            tag, table = x, (loc[i - 2] if isinstance(prev, int) else prev)
            continue
        if _is_branch(x):
            continue
        parts.append(str(x))
    return ".".join(parts), tag, table


def _known_type(x: str) -> bool:
    from ..components.registry import ROLES, type_names
    return x == "python" or any(x in type_names(r) for r in ROLES)


def _role_of(table: str | None) -> str | None:
    from .schema import COMPONENT_TABLES
    for key, (role, _) in COMPONENT_TABLES.items():
        if key.split(".")[-1] == table:
            return role
    return None


def _keys_of(tag: str | None, table: str | None) -> list[str]:
    from ..components.registry import lookup
    role = _role_of(table)
    if tag is None or role is None or tag == "python":
        return []
    try:
        return [k for k in lookup(role, tag).Spec.model_fields if k != "type"]
    except KeyError:
        return []


def _model_at(parts: list[str], root=None):
    """The pydantic model whose keys the table at ``parts`` (a dotted key's parents, from ``root``,
    the scenario by default) holds, or None."""
    import typing

    from pydantic import BaseModel
    from .schema import Scenario
    model = root or Scenario
    for part in parts:
        if part.isdigit():
            continue
        field = getattr(model, "model_fields", {}).get(part)
        if field is None:
            return None
        candidates = [field.annotation]
        found = None
        while candidates:
            ann = candidates.pop()
            if isinstance(ann, type) and issubclass(ann, BaseModel):
                found = ann
                break
            candidates.extend(typing.get_args(ann))
        if found is None:
            return None
        model = found
    return model


def _unknown_key(loc: str, tag, table) -> str:
    from .legacy import legacy_hint
    last = loc.rsplit(".", 1)[-1]
    keys = _keys_of(tag, table)
    parts = loc.split(".")
    if tag is None:
        # [satellite_defaults] holds a satellite's keys (applied under each [[satellites]] entry)
        model = _model_at(["satellites", *parts[1:-1]] if parts[0] == "satellite_defaults" else parts[:-1])
        if model is not None:
            keys = [k for k in model.model_fields if k != "type"]
    elif keys and table in parts:  # a table inside the component's (guidance.gains.K_rr)
        inner = [p for p in parts[parts.index(table) + 1:-1] if not p.isdigit()]
        if inner:
            from ..components.registry import lookup
            model = _model_at(inner, lookup(_role_of(table), tag).Spec)
            keys = [] if model is None else list(model.model_fields)
    if tag is not None and tag != "python" and not keys:
        return f"unknown key: {_role_of(table)} type {tag!r} takes no keys besides type"
    hint = legacy_hint(loc if "." not in loc else last) if ("." not in loc or last == "actuator_outages") else ""
    if hint:
        return f"unknown key (not part of the scenario schema); in satform 0.2 it is {hint}"
    if keys:
        close = difflib.get_close_matches(last, keys, n=1) or [k for k in keys if k.startswith(f"{last}_")][:1]
        near = f"; did you mean {close[0]!r}?" if close else ""  # a key without its unit suffix: the prefix
        where = f"{_role_of(table)} type {tag!r}" if tag else (f"[{loc.rsplit('.', 1)[0]}]" if "." in loc else
                                                             "the scenario's top level")
        if tag and len(parts) > 2 and not parts[-2].isdigit() and parts[-2] != table:
            where = f"[{'.'.join(parts[:-1])}] of {_role_of(table)} type {tag!r}"
        listing = f" (its keys: {', '.join(keys)})" if len(keys) <= 16 else ""
        return f"unknown key of {where}{near}{listing}"
    return "unknown key (not part of the scenario schema)"


def _plain(e: dict) -> str:
    """One sentence from a pydantic error: 'must be …'."""
    kind, ctx = e["type"], e.get("ctx") or {}
    if kind in ("too_short", "too_long"):
        return f"must have {ctx.get('min_length', ctx.get('max_length'))} items" + (
            f", got {ctx.get('actual_length')}" if "actual_length" in ctx else "")
    if kind == "list_type":
        return "must be a list (in TOML: [ ... ] for values, [[...]] entries for tables)"
    if kind in ("dict_type", "model_type"):
        return "must be a table"
    if kind == "missing":
        return "missing (required)"
    msg = e["msg"].removeprefix("Value error, ").replace("Input should be", "must be")
    if kind.endswith(("_parsing", "_type")) and "input" in e:  # a wrong type: show what was given
        msg += f" (got {_shown(e['input'])})"
    return msg


def _shown(value) -> str:
    """A value as the error shows it: a string quoted and named as one (TOML "600" is not 600)."""
    text = repr(value) if len(repr(value)) <= 40 else repr(value)[:37] + "..."
    return f"the string {text}" if isinstance(value, str) else text


def _error_lines(errors: list[dict]) -> list[str]:
    """One line per key: the key, the component type it belongs to, and what it accepts."""
    grouped: dict[str, list[dict]] = {}
    where: dict[str, tuple] = {}
    for e in errors:
        loc, tag, table = _location(e["loc"])
        kind = e["type"]
        if kind in ("union_tag_invalid", "union_tag_not_found"):
            loc = f"{loc}.type"
        grouped.setdefault(loc, []).append(e)
        where[loc] = (tag, table)
    lines = []
    for loc, errs in grouped.items():
        tag, table = where[loc]
        e = errs[0]
        kind = e["type"]
        if kind == "extra_forbidden":
            msg = _unknown_key(loc, tag, table)
        elif kind == "union_tag_invalid":
            ctx = e.get("ctx", {})
            role = next((r for r in map(_role_of, loc.split(".")) if r), "known")
            article = "an" if role[0] in "aeiou" else "a"
            msg = f"{ctx.get('tag')!r} is not {article} {role} type (known: {ctx.get('expected_tags')})"
        elif kind == "union_tag_not_found":
            msg = "missing: every component table says which component it is with type = \"...\""
        elif len(errs) > 1 and all(_is_branch(x) for x in (err["loc"][-1] for err in errs)):
            accepted = " or ".join(dict.fromkeys(_BRANCHES.get(err["loc"][-1], str(err["loc"][-1])) for err in errs))
            msg = f"{e.get('input')!r} is not accepted: give {accepted}"
        else:
            msg = _plain(e)
        if tag and kind not in ("extra_forbidden",):
            msg = f"{msg} ({_role_of(table)} type {tag!r})"
        lines.append(f"  {loc or '(top level)'}: {msg}")
    return lines


def _format_errors(err: ValidationError, origin: str, data: dict | None = None) -> str:
    lines = _error_lines(_blame_defaults(err.errors(), data or {}))
    return "\n".join([f"invalid scenario ({origin}):"] + list(dict.fromkeys(lines)))


def _blame_defaults(errors: list, data: dict) -> list:
    """An error in a key a satellite took from ``[satellite_defaults]`` is reported once, there
    (``satellite_defaults.mass_kg``), not once per satellite."""
    defaults, sats = data.get("satellite_defaults"), data.get("satellites")
    if not isinstance(defaults, dict) or not isinstance(sats, list):
        return errors
    out = []
    for e in errors:
        loc = e["loc"]
        if (len(loc) >= 3 and loc[0] == "satellites" and isinstance(loc[1], int) and loc[1] < len(sats)
                and isinstance(sats[loc[1]], dict) and loc[2] not in sats[loc[1]] and loc[2] in defaults):
            e = {**e, "loc": ("satellite_defaults", *loc[2:])}
        out.append(e)
    return out


def validate_scenario(data: dict, origin: str = "scenario") -> Scenario:
    """Validate raw TOML data into a :class:`Scenario`, raising :class:`ScenarioError`
    (a satform 0.1 file is first read in the 0.2 layout, :mod:`satform.scenario.legacy`)."""
    from .legacy import is_legacy, upgrade
    try:
        if is_legacy(data):
            data = upgrade(data, origin)
        return Scenario.model_validate(data)
    except ValidationError as err:
        raise ScenarioError(_format_errors(err, origin, data)) from None
    except ValueError as err:
        raise ScenarioError(f"invalid scenario ({origin}): {err}") from None


def scenario_folder(name_or_path: str | Path) -> Path | None:
    """The folder of a scenario file (where its ``FILE.py`` classes are found), None for a built-in."""
    p = Path(name_or_path)
    return p.resolve().parent if (p.suffix == ".toml" or p.is_file()) and p.is_file() else None


def scenario_data(text: str, origin: str, overrides: list[str] | None = None) -> dict:
    """The raw data of a scenario's TOML text with ``--set`` overrides applied, in the 0.2 layout.

    A satform 0.1 file (``kind = ...``) is upgraded first (:mod:`satform.scenario.legacy`); its
    overrides of 0.1 tables (``attitude_sync.k_q``) are applied before the upgrade and all others
    (``controller.k_q``) after it, so both layouts' keys work on it.
    """
    from .legacy import LEGACY_TABLES, is_legacy, upgrade
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"{origin}: not valid TOML: {err}") from None
    overrides = list(overrides or [])
    if not is_legacy(data):
        return apply_overrides(data, overrides)
    old = [o for o in overrides if o.split("=", 1)[0].strip().split(".")[0] in LEGACY_TABLES
           or o.split("=", 1)[0].strip() in ("kind", "translation")]
    data = apply_overrides(data, old)
    try:
        data = upgrade(data, origin)
    except ValueError as err:
        raise ScenarioError(f"invalid scenario ({origin}): {err}") from None
    return apply_overrides(data, [o for o in overrides if o not in old])


def load_scenario(name_or_path: str | Path, overrides: list[str] | None = None,
                  seed: int | None = None) -> Scenario:
    """Load a built-in scenario by name, or a TOML file, apply overrides and validate it."""
    text, origin = _resolve(name_or_path)
    data = scenario_data(text, origin, overrides)
    if seed is not None:
        data["seed"] = seed
    scenario = validate_scenario(data, origin)
    scenario.folder = scenario_folder(name_or_path)
    return scenario
