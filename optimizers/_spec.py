"""The registry's entry: a named, configured optimizer. The registry, the built-in table and
the plug-ins import it; it imports none of them."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

from .base import Optimizer

__all__ = ["Spec"]


@dataclass(frozen=True)
class Spec:
    name: str
    factory: Callable[..., Optimizer]  # factory(dim, budget, seed, **params)
    defaults: dict[str, Any] = field(default_factory=dict)
    description: str = ""
    #: None for built-in and ``register``-ed optimizers; for plug-ins the JSON-able identity of
    #: the code (:func:`optimizers.plugins.code_identity`: module, attribute, distribution,
    #: version, sha256 of the module file) -- every plug-in is built guarded
    plugin: dict | None = None
