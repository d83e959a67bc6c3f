"""numba's on-disk cache for the core, keyed on every source its compiled code is built from.

numba checks a cached function against the one file that defines it. The core's compiled code
spans files: the env's helpers (``env/compiled.py``) inline the kernel's law and call its
``_advance_one``, every compiled function folds the named offsets of ``kernel.py``,
``env/layout.py`` and ``gusts.py`` into its machine code, the action writer inlines
``boxmap.unit_to_value``. Left to numba, an
edit of ``kernel._law`` would leave the env's cached copy of the old law in place. Here every
cached function of the core is stamped with one hash of all of :data:`SOURCES` instead of its
own file's: an edit of any of them recompiles all of the core's cached code, and nothing stale
is ever loaded.

The stamp is numba's cache-locator hook (``get_source_stamp``). If a numba release moves the
hook, :data:`CACHE` is False and the core compiles without a disk cache (slower imports,
never stale code); tests/core/test_jitcache.py notices both.
"""
from __future__ import annotations

import hashlib
import os

#: Every file (relative to the package) whose source ends up in the core's compiled code: the
#: modules that define compiled functions and those whose constants they fold in
#: (tests/core/test_jitcache.py checks the list against the import statements).
SOURCES = ("_jitcache.py", "boxmap.py", "env/compiled.py", "env/layout.py", "gusts.py",
           "kernel.py", "params.py")
PACKAGE_DIR = os.path.dirname(os.path.abspath(__file__))


def source_stamp() -> str:
    """sha256 of the names and bytes of :data:`SOURCES`, in order."""
    h = hashlib.sha256()
    for rel in SOURCES:
        h.update(rel.encode() + b"\0")
        with open(os.path.join(PACKAGE_DIR, rel), "rb") as fh:
            h.update(fh.read())
    return h.hexdigest()


def _install() -> bool:
    """Put the package locator first in numba's list; False if numba's hook is not there."""
    try:
        from numba.core import caching, config
        impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl  # older numba: _CacheImpl
        chain = list(impl._locator_classes)
        base = caching._CacheLocator
    except (ImportError, AttributeError):
        return False
    if getattr(config, "CACHE_LOCATOR_CLASSES", None):  # the user's own list replaces ours
        return False
    if any(getattr(c, "_QUAD_ATT_ENV", False) for c in chain):
        return True
    stamp = source_stamp()

    class PackageStampLocator(base):
        """numba's usual locator for the file (where the cache lives, the function's
        disambiguator), with the package's :func:`source_stamp` as the freshness stamp."""

        _QUAD_ATT_ENV = True

        def __init__(self, inner):
            self._inner = inner

        def get_cache_path(self):
            return self._inner.get_cache_path()

        def ensure_cache_path(self):
            return self._inner.ensure_cache_path()

        def get_source_stamp(self):
            return stamp

        def get_disambiguator(self):
            return self._inner.get_disambiguator()

        @classmethod
        def from_function(cls, py_func, py_file):
            path = os.path.abspath(py_file)
            if os.path.dirname(path) not in (PACKAGE_DIR, os.path.join(PACKAGE_DIR, "env")):
                return None
            for other in chain:
                inner = other.from_function(py_func, py_file)
                if inner is not None:
                    return cls(inner)
            return None

    impl._locator_classes = [PackageStampLocator] + chain
    return True


#: Whether the core's compiled functions use numba's disk cache (``cache=CACHE``).
CACHE = _install()
