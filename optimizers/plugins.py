"""Optimizer plug-ins without a fork: ``module:attr`` names, entry points, the guard.

A plug-in is a factory with the registry's signature ``(dim, budget, seed, **params)``
returning an optimizer (an :class:`~optimizers.base.Optimizer`, or any object with ``ask()``
and ``tell(U, costs)``), or an ``Optimizer`` subclass. It is named either

* ``"mypkg.module:factory"`` -- imported on first use, nothing to install; or
* by an installed distribution's entry point in the group ``quad_att_env.optimizers``
  (``name = "mypkg.module:factory"`` in its ``pyproject.toml``), listed by
  ``optimizers.available()``; one that fails to load is listed by ``optimizers.broken()``.

Identity (:func:`code_identity`, the ``plugin`` field of its :class:`~optimizers._spec.Spec`
and of ``optimizers.identity(name)``): the module, the attribute, the installed distribution
and its version (``None`` for a module no distribution installed), and the sha256 of the
module's file, so an edited plug-in is a new contestant even without a version bump.

The guard. Every plug-in is built wrapped in :class:`Guarded`, which holds it to the ask/tell
contract and ends the run with a :class:`PluginError` naming the plug-in and what it did when
it raises (in its factory, ``ask``, ``tell`` or ``close``; an ``ImportError`` from the factory
passes through unchanged, as a missing dependency of a built-in does), asks more points than
its budget has left, asks an array of the wrong shape, asks non-finite values or points
outside the unit cube (a plug-in built on ``Optimizer`` has ``clip_asks = False``: its
``_ask`` is not silently clipped), or stops before its budget is used. ``tell`` costs are
checked finite by the base class before they reach the plug-in. The best point is the guard's
own record of what was evaluated, whatever the plug-in recommends.
"""

from __future__ import annotations

import hashlib
import importlib
import sys
from functools import lru_cache
from importlib import metadata

import numpy as np

from ._spec import Spec
from .base import Optimizer

__all__ = ["PluginError", "Guarded", "guard", "resolve", "code_identity", "load_entry_points"]


class PluginError(RuntimeError):
    """A plug-in optimizer raised or broke the ask/tell contract (the message says which)."""


# ================================================================================================
# resolution and identity
# ================================================================================================
def _split(name: str) -> tuple[str, str]:
    module, _, attr = name.partition(":")
    if not module or not attr or ":" in attr:
        raise ValueError(f"optimizer {name!r}: a plug-in name is 'module:attr' (e.g. "
                         f"'mypkg.opt:factory'), with one ':'")
    return module, attr


def _check_factory(name: str, obj):
    if isinstance(obj, type) and not issubclass(obj, Optimizer):
        if not (hasattr(obj, "ask") and hasattr(obj, "tell")):
            raise ValueError(f"optimizer {name!r}: class {obj.__qualname__} is neither an "
                             f"optimizers.Optimizer subclass nor has ask() and tell()")
    elif not callable(obj):
        raise ValueError(f"optimizer {name!r}: {obj!r} is not callable; a plug-in is a factory "
                         f"(dim, budget, seed, **params) -> Optimizer or an Optimizer subclass")
    return obj


def _file_sha256(module_name: str) -> str | None:
    path = getattr(sys.modules.get(module_name), "__file__", None)
    if not path:
        return None
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


@lru_cache(maxsize=1)
def _packages_distributions() -> dict:
    return metadata.packages_distributions()


def _distribution(module_name: str) -> tuple[str | None, str | None]:
    dists = _packages_distributions().get(module_name.split(".")[0], [])
    if not dists:
        return None, None
    name = sorted(dists)[0]
    try:
        return name, metadata.version(name)
    except metadata.PackageNotFoundError:
        return name, None


def code_identity(module: str, attr: str, distribution: str | None = None,
                  version: str | None = None) -> dict:
    """JSON-able identity of the plug-in ``module:attr`` (the module must be imported):
    ``factory``, ``module``, ``attr``, ``distribution``, ``version``, ``sha256`` (of the
    module's file). Without ``distribution`` it is looked up with
    ``importlib.metadata.packages_distributions()``."""
    if distribution is None:
        distribution, version = _distribution(module)
    return {"factory": f"{module}:{attr}", "module": module, "attr": attr,
            "distribution": distribution, "version": version, "sha256": _file_sha256(module)}


_RESOLVED: dict[str, Spec] = {}


def _description(obj) -> str:
    doc = (getattr(obj, "__doc__", None) or "").strip()
    return doc.splitlines()[0] if doc else ""


def resolve(name: str) -> Spec:
    """The :class:`Spec` of the plug-in ``"module:attr"`` (imported once per process, its
    identity taken then); ValueError naming what cannot be imported or found."""
    if name in _RESOLVED:
        return _RESOLVED[name]
    module, attr = _split(name)
    try:
        obj = importlib.import_module(module)
    except Exception as exc:  # noqa: BLE001 - any import failure is the user's input error
        raise ValueError(f"optimizer {name!r}: module {module!r} cannot be imported "
                         f"({type(exc).__name__}: {exc})") from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"optimizer {name!r}: module {module!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    s = Spec(name, _check_factory(name, obj), {}, _description(obj), code_identity(module, attr))
    _RESOLVED[name] = s
    return s


def load_entry_points(group: str, broken: dict) -> list[Spec]:
    """Load every entry point of ``group`` (name = optimizer name, value = ``module:attr``);
    the ones that fail are recorded in ``broken`` (name -> error) and left out."""
    specs, seen = [], set()
    for ep in sorted(metadata.entry_points(group=group), key=lambda e: e.name):
        dist = getattr(ep, "dist", None)
        where = f"{ep.value} from {dist.name} {dist.version}" if dist is not None else ep.value
        if ep.name in seen:
            broken[ep.name] = f"entry point {ep.name!r} ({where}) is announced twice"
            continue
        seen.add(ep.name)
        try:
            obj = _check_factory(ep.name, ep.load())
            ident = code_identity(ep.module, ep.attr, dist.name if dist else None,
                                  dist.version if dist else None)
        except Exception as exc:  # noqa: BLE001 - a broken plug-in must not break the registry
            broken[ep.name] = f"{where}: {type(exc).__name__}: {exc}"
            continue
        specs.append(Spec(ep.name, obj, {}, _description(obj), ident))
    return specs


# ================================================================================================
# the guard
# ================================================================================================
def _rows(mask) -> list[int]:
    return np.flatnonzero(mask).tolist()


class Guarded(Optimizer):
    """``inner`` (a plug-in's optimizer) held to the ask/tell contract; see the module
    docstring. The plug-in is ``self.inner``; counts, the best point and ``stop()`` are the
    guard's (the base class's strict bookkeeping)."""

    def __init__(self, inner, name: str, dim, budget: int):
        super().__init__(dim, budget, seed=0)       # the guard draws nothing
        self.inner = inner
        self.name = name
        self.picklable = bool(getattr(inner, "picklable", False))
        self.invariance = getattr(inner, "invariance", "none")
        if isinstance(inner, Optimizer):
            inner.clip_asks = False

    @property
    def batch_size(self) -> int:
        return int(getattr(self.inner, "batch_size", 1))

    def _fail(self, what: str):
        return PluginError(f"plug-in {self.name!r} {what} (after {self.n_evals} of "
                           f"{self.budget} evaluations)")

    def _call(self, method: str, *args):
        try:
            return getattr(self.inner, method)(*args)
        except Exception as exc:  # noqa: BLE001 - every plug-in failure becomes a PluginError
            raise self._fail(f"raised in {method}(): {type(exc).__name__}: {exc}") from exc

    def _ask(self) -> np.ndarray:
        stop = getattr(self.inner, "stop", None)
        reason = self._call("stop") if stop is not None else ""
        if reason:
            raise self._fail(f"stopped ({reason!r}) before its budget was used; a plug-in must "
                             f"ask until the budget")
        raw = self._call("ask")
        try:
            U = np.array(raw, dtype=float)
        except (TypeError, ValueError) as exc:
            raise self._fail(f"asked {type(raw).__name__} that is not an array of floats "
                             f"({exc})") from None
        if U.ndim != 2 or U.shape[0] < 1 or U.shape[1] != self.dim:
            raise self._fail(f"asked an array of shape {U.shape}; expected (k >= 1, {self.dim})")
        left = self.budget - self.n_evals
        if U.shape[0] > left:
            raise self._fail(f"asked {U.shape[0]} points with {left} evaluations of its budget "
                             f"left (budget broken)")
        bad = ~np.all(np.isfinite(U), axis=1)
        if bad.any():
            raise self._fail(f"asked non-finite points (rows {_rows(bad)}, e.g. "
                             f"{U[bad][0].tolist()})")
        out = np.any((U < 0.0) | (U > 1.0), axis=1)
        if out.any():
            raise self._fail(f"asked points outside the unit cube [0, 1]^{self.dim} (rows "
                             f"{_rows(out)}, e.g. {U[out][0].tolist()})")
        return U

    def _tell(self, U: np.ndarray, costs: np.ndarray) -> None:
        self._call("tell", U, costs)

    def close(self) -> None:
        if hasattr(self.inner, "close"):
            self._call("close")

    def __repr__(self):
        return f"Guarded({self.name!r}, {self.inner!r})"


def guard(inner, name: str, dim, budget: int) -> Guarded:
    """Wrap the optimizer ``inner`` built for ``(dim, budget)`` as the plug-in ``name``."""
    if not (callable(getattr(inner, "ask", None)) and callable(getattr(inner, "tell", None))):
        raise PluginError(f"plug-in {name!r}: its factory returned {type(inner).__name__}, not "
                          f"an optimizer (needs ask() and tell(U, costs))")
    return Guarded(inner, name, dim, budget)


def build_guarded(s: Spec, dim, budget, seed, params: dict) -> Guarded:
    """Build the plug-in ``s`` and guard it (``optimizers.make`` does this for plug-ins)."""
    try:
        inner = s.factory(dim, budget, seed, **params)
    except ImportError:
        raise
    except Exception as exc:  # noqa: BLE001
        raise PluginError(f"plug-in {s.name!r} raised while being built "
                          f"({type(exc).__name__}: {exc})") from exc
    return guard(inner, s.name, dim, budget)
