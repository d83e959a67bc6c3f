"""A worked quad-att-env plug-in (docs/plugins.md): two optimizers and one policy.

* ``example-compass`` -- :class:`~.compass.CompassSearch`, an ``optimizers.Optimizer``
  subclass (ask/tell written against the house's base class);
* ``example-powell`` -- :func:`~.powell.powell`, scipy's Powell method behind ask/tell through
  ``optimizers.from_minimize``;
* ``quadatt_plugin_example.policy:HeldGains`` -- a policy for ``quadatt evaluate-agent``.
"""
__version__ = "0.1.0"
