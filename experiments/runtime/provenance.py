"""Who ran an experiment: versions, platform and git state of the coordinator (stored beside
every run and policy)."""
from __future__ import annotations

import os


def _version(pkg: str) -> str | None:
    from importlib import metadata

    try:
        return metadata.version(pkg)
    except metadata.PackageNotFoundError:
        return None


def _git(here: str) -> tuple[str | None, int | None]:
    """(HEAD commit, 1 if the work tree has changes) of the checkout holding ``here``; Nones
    outside a git checkout or without git."""
    import subprocess

    commit, dirty = None, None
    try:
        commit = subprocess.run(["git", "-C", here, "rev-parse", "HEAD"], capture_output=True,
                                text=True, timeout=5, check=True).stdout.strip() or None
        st = subprocess.run(["git", "-C", here, "status", "--porcelain"], capture_output=True,
                            text=True, timeout=5, check=True).stdout
        dirty = int(bool(st.strip()))
    except (OSError, subprocess.SubprocessError):
        pass
    return commit, dirty


def provenance() -> dict:
    """Versions, platform and git state of the coordinator (stored beside every run)."""
    import platform
    import sys

    import quad_att_env

    commit, dirty = _git(os.path.dirname(os.path.abspath(__file__)))
    return {"version": quad_att_env.__version__, "git_commit": commit, "git_dirty": dirty,
            "numpy": _version("numpy"), "numba": _version("numba"), "scipy": _version("scipy"),
            "gymnasium": _version("gymnasium"), "sb3": _version("stable-baselines3"),
            "python": sys.version.split()[0], "platform": platform.platform()}
