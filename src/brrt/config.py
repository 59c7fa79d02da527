"""Typed settings from plain mappings: unknown or mistyped keys are errors that name the key.

A seed (an integer field named ``seed`` or ``*_seed``) must be >= 0: NumPy's seeding refuses negative ones, and
it is better said here, naming the key, than by a traceback inside a stage.

The library never sees Hydra or OmegaConf objects: stage scripts turn their config section into a plain dict
(``OmegaConf.to_container``) and call :func:`from_mapping` with the dataclass the library expects.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import types
import typing
from typing import Any, Mapping, TypeVar

from brrt.errors import ConfigError

T = TypeVar("T")


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _coerce(value: Any, tp: Any, key: str) -> Any:
    """Check ``value`` against the annotation ``tp`` (ints accepted for floats, lists for tuples; numpy's integers
    and reals as Python's)."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(value, arg, key)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(f"config key '{key}': {value!r} matches none of {[_type_name(a) for a in args]}")
    if origin is typing.Literal:
        if value not in args:
            raise ConfigError(f"config key '{key}': {value!r} is not one of {list(args)}")
        return value
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, Mapping):
            raise ConfigError(f"config key '{key}': expected a mapping, got {value!r}")
        return from_mapping(tp, value, prefix=key)
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"config key '{key}': expected a list, got {value!r}")
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(value) != len(args):
                raise ConfigError(f"config key '{key}': expected {len(args)} values, got {len(value)}")
            return tuple(_coerce(v, a, f"{key}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
        elem = args[0] if args else Any
        out = [_coerce(v, elem, f"{key}[{i}]") for i, v in enumerate(value)]
        return tuple(out) if origin is tuple else out
    if origin is dict or tp is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(f"config key '{key}': expected a mapping, got {value!r}")
        return dict(value)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"config key '{key}': expected true/false, got {value!r}")
        return value
    if tp is int:  # numpy's integers too (a settings dict built in Python), stored as plain ints
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise ConfigError(f"config key '{key}': expected an integer, got {value!r}")
        return int(value)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise ConfigError(f"config key '{key}': expected a number, got {value!r}")
        if not math.isfinite(float(value)):
            raise ConfigError(f"config key '{key}': non-finite value {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"config key '{key}': expected a string, got {value!r}")
        return value
    return value


def check_seed(value: Any, key: str) -> int:
    """``value`` as an ``int`` if it is an integer >= 0 (a numpy integer too), else ConfigError (``key`` the dotted
    config key): a settings class sets its seed to it in ``__post_init__``, so a seed built in Python is checked as
    one read through :func:`from_mapping` is, and a numpy integer is stored as a plain one (JSON, settings keys)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ConfigError(f"config key '{key}' must be an integer >= 0, got {value!r}")
    if value < 0:
        raise ConfigError(f"config key '{key}' must be >= 0, got {value!r}")
    return int(value)


def _is_seed(name: str, tp: Any) -> bool:
    return tp is int and (name == "seed" or name.endswith("_seed"))


def from_mapping(cls: type[T], data: Mapping[str, Any] | None, prefix: str = "") -> T:
    """Build the frozen dataclass ``cls`` from ``data``, rejecting unknown keys and wrong types.

    ``prefix`` is the dotted path of ``data`` in the whole config, used in error messages
    (``config key 'scene.n_trian' is unknown``).
    """
    data = dict(data or {})
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    dot = f"{prefix}." if prefix else ""
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(
            f"config key '{dot}{unknown[0]}' is unknown (known keys{(' in ' + prefix) if prefix else ''}: "
            f"{', '.join(sorted(fields))})"
        )
    kwargs = {}
    for name, f in fields.items():
        if name in data:
            kwargs[name] = _coerce(data[name], hints[name], f"{dot}{name}")
            if _is_seed(name, hints[name]) and kwargs[name] < 0:
                raise ConfigError(f"config key '{dot}{name}' must be >= 0, got {kwargs[name]}")
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:  # type: ignore[misc]
            raise ConfigError(f"config key '{dot}{name}' is missing")
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"config section '{prefix or cls.__name__}': {exc}") from exc
