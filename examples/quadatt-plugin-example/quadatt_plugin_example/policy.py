"""A policy for ``quadatt evaluate-agent --agent quadatt_plugin_example.policy:HeldGains``."""
from __future__ import annotations

import numpy as np


class HeldGains:
    """Holds one gain vector for the whole episode (``--mode gains``): the action is the
    centre of the env's action box [-1, 1]^12, i.e. the geometric middle of every gain's
    bounds. Any object with ``predict(obs)`` (or a plain callable ``obs -> action``) works."""

    def predict(self, obs, deterministic=True):
        return np.zeros(12, dtype=np.float32), None
