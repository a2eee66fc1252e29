"""Typed, frozen configurations that round-trip through JSON.

Every configuration in patchdata is a frozen dataclass saved next to what it configured
(manifests, MCAP attachments, model bundles). :class:`DictConfig` gives each one
``to_dict()`` and ``from_dict()``; :func:`config_from_dict` rebuilds nested dataclasses and
tuples from their JSON form using the field types, and ignores keys it does not know (a
newer writer's extra fields, or derived values such as a detector's ``bound_z``).

Usage::

    @dataclass(frozen=True)
    class MyConfig(DictConfig):
        steps: int = 3
        sizes: tuple[int, ...] = (1, 2)

    MyConfig.from_dict(json.loads(json.dumps(MyConfig().to_dict()))) == MyConfig()   # True
"""

from __future__ import annotations

import dataclasses
import types
import typing
from typing import Any, TypeVar

T = TypeVar("T")


def _coerce(tp: Any, value: Any) -> Any:
    if value is None:
        return None
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        options = [a for a in typing.get_args(tp) if a is not type(None)]
        return _coerce(options[0], value) if len(options) == 1 else value
    if dataclasses.is_dataclass(tp) and isinstance(value, dict):
        return config_from_dict(tp, value)
    if origin is tuple and isinstance(value, (list, tuple)):
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(args[0], v) for v in value)
        if args and len(args) == len(value):
            return tuple(_coerce(a, v) for a, v in zip(args, value))
        return tuple(value)
    return value


def config_from_dict(cls: type[T], data: dict) -> T:
    """An instance of dataclass ``cls`` from its ``asdict`` form (unknown keys ignored)."""
    hints = typing.get_type_hints(cls)
    kwargs = {f.name: _coerce(hints.get(f.name, Any), data[f.name]) for f in dataclasses.fields(cls) if f.init and f.name in data}
    return cls(**kwargs)


class DictConfig:
    """Mixin for frozen dataclass configs: ``to_dict`` and ``from_dict``."""

    def to_dict(self) -> dict:
        """JSON-ready form."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict):
        """Inverse of :meth:`to_dict` (unknown keys are ignored)."""
        return config_from_dict(cls, data)
