"""Registry of named, configured optimizers (duplicate names refused), and plug-ins.

Names resolve in this order:

1. registered names (the built-ins of :mod:`optimizers._builtin`, registered when this
   module is imported, and whatever ``register`` added);
2. installed plug-ins: entry points of the group ``quad_att_env.optimizers``
   (:data:`ENTRY_POINT_GROUP`), loaded on first use; one that fails to load is left out of
   ``available()`` and listed by :func:`broken` with its error;
3. registered prefixes (``ng:<Name>``; ``optuna:<sampler>`` whose library is missing, which
   raises the ImportError naming the extra when built);
4. ``module:attr`` (e.g. ``mypkg.opt:factory``): any importable factory or ``Optimizer``
   subclass, no installation needed.

Plug-ins (2 and 4) are built through :func:`optimizers.plugins.guard`, so a plug-in that
raises, breaks its budget, asks outside the cube or asks NaN ends its run with a
:class:`~optimizers.plugins.PluginError` naming what it did.

The arrows point one way: this module reads the built-in table (:mod:`optimizers._builtin`)
and asks :mod:`optimizers.plugins` to resolve plug-ins; both of those import only the entry
type :class:`~optimizers._spec.Spec` (re-exported here), never the registry.
"""

from __future__ import annotations

from typing import Callable

from . import _builtin
from ._spec import Spec
from .base import Optimizer
from .plugins import build_guarded, load_entry_points, resolve

__all__ = ["register", "register_prefix", "make", "available", "spec", "identity", "broken",
           "Spec", "ENTRY_POINT_GROUP"]

#: The entry-point group installed plug-ins announce themselves in (``name = "pkg.mod:attr"``).
ENTRY_POINT_GROUP = "quad_att_env.optimizers"

_REGISTRY: dict[str, Spec] = {}
#: ``prefix -> resolver(rest) -> Spec``: names ``prefix + rest`` that are not registered are
#: built on demand (e.g. ``ng:<any Nevergrad registry name>``); not listed by ``available()``.
_PREFIXES: dict[str, Callable[[str], Spec]] = {}
_BROKEN: dict[str, str] = {}        # entry-point plug-ins that failed to load: name -> error
_LOADED = {"entry_points": False}


def _add(s: Spec) -> None:
    if not isinstance(s.name, str) or not s.name:
        raise ValueError(f"optimizer name must be a non-empty str, got {s.name!r}")
    if s.name in _REGISTRY:
        raise ValueError(f"optimizer name {s.name!r} is already registered "
                         f"(registered: {sorted(_REGISTRY)})")
    if not callable(s.factory):
        raise TypeError(f"factory for {s.name!r} must be callable, got {s.factory!r}")
    _REGISTRY[s.name] = s


def _add_prefix(prefix: str, resolver: Callable[[str], Spec]) -> None:
    if not isinstance(prefix, str) or not prefix.endswith(":"):
        raise ValueError(f"prefix must be a str ending with ':', got {prefix!r}")
    if prefix in _PREFIXES:
        raise ValueError(f"prefix {prefix!r} is already registered")
    _PREFIXES[prefix] = resolver


for _s in _builtin.BUILTINS:
    _add(_s)
for _p, _r in _builtin.PREFIXES.items():
    _add_prefix(_p, _r)
del _s, _p, _r


def _load() -> None:
    """Register the installed plug-ins (once per process, on first use: it reads every
    installed distribution's metadata)."""
    if not _LOADED["entry_points"]:
        _LOADED["entry_points"] = True
        for s in load_entry_points(ENTRY_POINT_GROUP, _BROKEN):
            if s.name in _REGISTRY:
                _BROKEN[s.name] = (f"entry point {s.name!r} ({s.plugin['factory']}) clashes "
                                   f"with the registered optimizer of that name")
            else:
                _REGISTRY[s.name] = s


def register(name: str, factory: Callable[..., Optimizer], *, description: str = "",
             **defaults) -> None:
    """Register ``factory`` (a class or callable ``(dim, budget, seed, **params)``) as ``name``
    with keyword ``defaults`` that ``make`` may override. Duplicate names raise ValueError."""
    _load()
    _add(Spec(name, factory, dict(defaults), description))


def register_prefix(prefix: str, resolver: Callable[[str], Spec]) -> None:
    """Resolve unregistered names ``prefix + rest`` with ``resolver(rest) -> Spec`` (which
    raises ValueError for an unknown ``rest``). Duplicate prefixes raise ValueError."""
    _add_prefix(prefix, resolver)


def available() -> list[str]:
    """Registered names (built-ins in registration order, then installed plug-ins)."""
    _load()
    return list(_REGISTRY)


def broken() -> dict[str, str]:
    """Installed plug-ins (entry points) that failed to load: name -> the error."""
    _load()
    return dict(_BROKEN)


def spec(name: str) -> Spec:
    """The :class:`Spec` of ``name`` (see the module docstring for the resolution order);
    ValueError naming the name and what is allowed."""
    _load()
    if name in _REGISTRY:
        return _REGISTRY[name]
    if name in _BROKEN:
        raise ValueError(f"optimizer {name!r} is an installed plug-in that failed to load: "
                         f"{_BROKEN[name]}")
    if not isinstance(name, str):
        raise ValueError(f"optimizer name must be a str, got {name!r}")
    for prefix, resolver in _PREFIXES.items():
        if name.startswith(prefix):
            return resolver(name[len(prefix):])
    if ":" in name:
        return resolve(name)
    raise ValueError(f"unknown optimizer {name!r}; available: {available()} (or a plug-in "
                     f"'module:attr', e.g. 'mypkg.opt:factory')")


def identity(name: str) -> dict:
    """What decides an optimizer's behaviour, as a JSON-able dict: ``factory`` (module and
    qualified name) and ``defaults``; for a plug-in also ``plugin`` (module, attribute,
    installed distribution and version, sha256 of the module file), so an edited plug-in is a
    new contestant. Built-in identities are the leaderboard's ``optimizer_params`` as before."""
    s = spec(name)
    f = s.factory
    out = {"factory": f"{f.__module__}.{getattr(f, '__qualname__', repr(f))}",
           "defaults": {k: _jsonable(v) for k, v in s.defaults.items()}}
    if s.plugin is not None:
        out["factory"] = s.plugin["factory"]
        out["plugin"] = dict(s.plugin)
    return out


def _jsonable(v):
    if isinstance(v, (str, int, float, bool)) or v is None:
        return v
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    return repr(v)


def make(name: str, dim=None, budget: int | None = None, seed=None, *, box=None,
         **params) -> Optimizer:
    """Build the optimizer ``name`` (registered, installed plug-in, ``ng:<Name>`` or
    ``module:attr``).

    ``dim`` is an int or a :class:`~optimizers.box.Box` (``box=`` is an alias);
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
    if s.plugin is not None:
        return build_guarded(s, dim, budget, seed, kwargs)
    return s.factory(dim, budget, seed, **kwargs)
