"""The machinery of specs: frozen dataclasses that validate themselves beside their fields.

A field declares its rule where it is defined (``latency_s: float = param(0.008, non_negative)``);
a spec's ``check`` method holds the rules that tie fields together and raises ``SpecError`` naming
the field. ``build`` turns plain data (YAML) into a spec tree and reports the first violation as a
``ConfigError`` naming the dotted key (``encoders.latency_s``) and what was expected. Every number
must be finite: NaN and inf are refused wherever a number is expected.

A ``SpecTable`` is a section keyed by registry name (``estimators.ppf``, ``fusion.ransac``): its
entries come from a registry of spec classes, so a plugin that registers a new estimator gets its
own section without touching the schema.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import types
import typing
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

from scanbot.errors import ConfigError


class SpecError(Exception):
    """Raised by a spec's ``check``: ``field`` (relative to the spec) breaks ``message``."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(message)
        self.field = field
        self.message = message


# ---------------------------------------------------------------------------------------------
# Field rules: each is a callable returning None when the value is fine, else the expectation.


@dataclass(frozen=True)
class Rule:
    """``test`` applies to a value, or to each item of a tuple unless ``whole``; ``expectation``
    completes "must ..." in the message."""

    test: Callable[[Any], bool]
    expectation: str
    whole: bool = False

    def __call__(self, value: Any) -> str | None:
        if isinstance(value, tuple) and not self.whole:
            return None if all(self.test(v) for v in value) else f"must all {self.expectation}"
        return None if self.test(value) else f"must {self.expectation}"


positive = Rule(lambda v: v > 0, "be positive")
non_negative = Rule(lambda v: v >= 0, "be >= 0")
probability = Rule(lambda v: 0 <= v <= 1, "be within [0, 1]")
nonempty = Rule(lambda v: len(v) > 0, "not be empty", whole=True)


def within(lo: float, hi: float, *, open_lo: bool = False, open_hi: bool = False) -> Rule:
    left, right = "(" if open_lo else "[", ")" if open_hi else "]"
    return Rule(
        lambda v: (v > lo if open_lo else v >= lo) and (v < hi if open_hi else v <= hi),
        f"be within {left}{lo:g}, {hi:g}{right}",
    )


def at_least(n: float) -> Rule:
    return Rule(lambda v: v >= n, f"be at least {n:g}")


def one_of(*choices: str) -> Rule:
    return Rule(lambda v: v in choices, "be one of " + ", ".join(f"'{c}'" for c in choices))


def length(n: int) -> Rule:
    return Rule(lambda v: len(v) == n, f"hold {n} values", whole=True)


def param(default: Any, *rules: Rule) -> Any:
    """A spec field with its default and its rules (applied to a value, or to every item of a
    tuple; a None value of an optional field passes)."""
    return dataclasses.field(default=default, metadata={"rules": rules})


def rules_of(f: dataclasses.Field) -> tuple[Rule, ...]:
    return f.metadata.get("rules", ())


# ---------------------------------------------------------------------------------------------
# Sections keyed by registry name


class SpecTable(Mapping):
    """An immutable mapping name -> spec, one entry per registered spec class (defaults filled
    in). Entries read as attributes too: ``scenario.estimators.ppf``."""

    def __init__(self, entries: Mapping[str, Any]) -> None:
        object.__setattr__(self, "_entries", dict(entries))

    def __getitem__(self, name: str) -> Any:
        return self._entries[name]

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__"):  # not an entry (pickle asks for __setstate__ and the like)
            raise AttributeError(name)
        try:
            return self._entries[name]
        except KeyError:
            raise AttributeError(name) from None

    def __reduce__(self):  # to the estimation's worker process
        return (type(self), (self._entries,))

    def __setattr__(self, name: str, value: Any) -> None:
        raise dataclasses.FrozenInstanceError(name)

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, SpecTable) and self._entries == other._entries

    def __hash__(self) -> int:
        return hash(tuple(self._entries.items()))

    def __repr__(self) -> str:
        return f"SpecTable({self._entries!r})"

    @classmethod
    def defaults(cls, registry: Mapping[str, type]) -> SpecTable:
        return cls({name: spec_cls() for name, spec_cls in registry.items()})


def spec_table(registry: Mapping[str, type]) -> Any:
    """A SpecTable field whose entries come from ``registry`` (name -> spec class)."""
    return dataclasses.field(
        default_factory=lambda: SpecTable.defaults(registry), metadata={"registry": registry}
    )


# ---------------------------------------------------------------------------------------------
# Plain data <-> specs


def to_plain(value: Any) -> Any:
    """A spec tree as plain data (dicts, lists, scalars), in field order."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: to_plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, SpecTable):
        return {k: to_plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_plain(v) for v in value]
    return value


def build(cls: type, data: Any, *, prefix: str = "", source: str = "scenario") -> Any:
    """The spec ``cls`` from plain ``data``, validated; ``prefix`` is the dotted key of ``data``."""
    if not isinstance(data, dict):
        where = f"'{prefix.rstrip('.')}'" if prefix else "the top level"
        raise ConfigError(f"{source}: {where} must be a mapping of keys, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in data:
        if key not in fields:
            _unknown(source, f"{prefix}{key}", str(key), list(fields))
    kwargs = {}
    for name, f in fields.items():
        key = f"{prefix}{name}"
        if name in data:
            if "registry" in f.metadata:
                kwargs[name] = _build_table(f.metadata["registry"], data[name], key, source)
            else:
                kwargs[name] = _coerce(hints[name], data[name], key, source)
        value = kwargs.get(name, _default(f))
        _check_field(f, value, key, source)
    spec = cls(**kwargs)
    check = getattr(spec, "check", None)
    if check is not None:
        try:
            check()
        except SpecError as exc:
            raise ConfigError(f"{source}: '{prefix}{exc.field}' {exc.message}") from None
    return spec


def _default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    return f.default_factory()


def _unknown(source: str, key: str, name: str, valid: list[str]) -> None:
    close = difflib.get_close_matches(name, valid, n=1)
    hint = f" (did you mean '{close[0]}'?)" if close else ""
    raise ConfigError(f"{source}: unknown key '{key}'{hint}; valid keys here: {', '.join(valid)}")


def _build_table(registry: Mapping[str, type], data: Any, key: str, source: str) -> SpecTable:
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: '{key}' must be a mapping of names to settings")
    for name in data:
        if name not in registry:
            _unknown(source, f"{key}.{name}", str(name), list(registry))
    return SpecTable(
        {
            name: build(spec_cls, data[name] or {}, prefix=f"{key}.{name}.", source=source)
            if name in data
            else spec_cls()
            for name, spec_cls in registry.items()
        }
    )


def _check_field(f: dataclasses.Field, value: Any, key: str, source: str) -> None:
    if value is None:
        return
    for rule in rules_of(f):
        problem = rule(value)
        if problem:
            raise ConfigError(f"{source}: '{key}' {problem}, got {_show(value)}")


def _show(value: Any) -> str:
    if isinstance(value, tuple):
        return "[" + ", ".join(_show(v) for v in value) + "]"
    return repr(value)


def _coerce(tp: Any, value: Any, key: str, source: str) -> Any:
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        return build(tp, value, prefix=key + ".", source=source)
    if origin in (types.UnionType, typing.Union):
        if value is None:
            return None
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return _coerce(args[0], value, key, source)
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{source}: '{key}' must be a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(args[0], v, f"{key}[{i}]", source) for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{source}: '{key}' must be a list of {len(args)} values, got {value!r}")
        return tuple(
            _coerce(a, v, f"{key}[{i}]", source) for i, (a, v) in enumerate(zip(args, value, strict=True))
        )
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{source}: '{key}' must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{source}: '{key}' must be an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, str):  # YAML 1.1 reads 1e-4 (no dot) as a string
            value = _number_text(value, key, source)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{source}: '{key}' must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{source}: '{key}' must be a finite number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{source}: '{key}' must be a string, got {value!r}")
        return value
    raise TypeError(f"unsupported schema type {tp} for {key}")  # a schema bug, not user input


def _number_text(text: str, key: str, source: str) -> float | str:
    """A number written as text (``1e-4``, which YAML 1.1 leaves a string), else the text itself
    (refused by the type check); ``nan`` and ``inf`` are refused here."""
    try:
        number = float(text)
    except ValueError:
        return text
    if not math.isfinite(number):
        raise ConfigError(f"{source}: '{key}' must be a finite number, got {text!r}")
    return number
