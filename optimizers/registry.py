"""Registry of named, configured optimizers (duplicate names refused)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

from .base import Optimizer

__all__ = ["register", "register_prefix", "make", "available", "spec"]


@dataclass(frozen=True)
class Spec:
    name: str
    factory: Callable[..., Optimizer]  # factory(dim, budget, seed, **params)
    defaults: dict[str, Any] = field(default_factory=dict)
    description: str = ""


_REGISTRY: dict[str, Spec] = {}
#: ``prefix -> resolver(rest) -> Spec``: names ``prefix + rest`` that are not registered are
#: built on demand (e.g. ``ng:<any Nevergrad registry name>``); not listed by ``available()``.
_PREFIXES: dict[str, Callable[[str], Spec]] = {}


def register(name: str, factory: Callable[..., Optimizer], *, description: str = "",
             **defaults) -> None:
    """Register ``factory`` (a class or callable ``(dim, budget, seed, **params)``) as ``name``
    with keyword ``defaults`` that ``make`` may override. Duplicate names raise ValueError."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"optimizer name must be a non-empty str, got {name!r}")
    if name in _REGISTRY:
        raise ValueError(f"optimizer name {name!r} is already registered "
                         f"(registered: {sorted(_REGISTRY)})")
    if not callable(factory):
        raise TypeError(f"factory for {name!r} must be callable, got {factory!r}")
    _REGISTRY[name] = Spec(name, factory, dict(defaults), description)


def register_prefix(prefix: str, resolver: Callable[[str], Spec]) -> None:
    """Resolve unregistered names ``prefix + rest`` with ``resolver(rest) -> Spec`` (which
    raises ValueError for an unknown ``rest``). Duplicate prefixes raise ValueError."""
    if not isinstance(prefix, str) or not prefix.endswith(":"):
        raise ValueError(f"prefix must be a str ending with ':', got {prefix!r}")
    if prefix in _PREFIXES:
        raise ValueError(f"prefix {prefix!r} is already registered")
    _PREFIXES[prefix] = resolver


def available() -> list[str]:
    """Registered names, in registration order."""
    return list(_REGISTRY)


def spec(name: str) -> Spec:
    if name in _REGISTRY:
        return _REGISTRY[name]
    for prefix, resolver in _PREFIXES.items():
        if isinstance(name, str) and name.startswith(prefix):
            return resolver(name[len(prefix):])
    raise ValueError(f"unknown optimizer {name!r}; available: {available()}")


def make(name: str, dim=None, budget: int | None = None, seed=None, *, box=None,
         **params) -> Optimizer:
    """Build the registered optimizer ``name``.

    ``dim`` is an int or a :class:`~optimizers.base.Box` (``box=`` is an alias);
    ``params`` override the registered defaults; unknown parameters raise TypeError.
    """
    s = spec(name)
    if box is not None:
        if dim is not None:
            raise TypeError("give either dim or box, not both")
        dim = box
    if dim is None:
        raise TypeError("make() needs dim (int) or box (Box)")
    if budget is None:
        raise TypeError("make() needs budget (int >= 1)")
    kwargs = {**s.defaults, **params}
    return s.factory(dim, budget, seed, **kwargs)
