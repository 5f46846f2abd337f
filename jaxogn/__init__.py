"""jaxogn: end-to-end vectorised JAX training for Crazyflie object-goal navigation.

Submodules (all pure functions over pytrees): ``vehicle``, ``dynamics``, ``pid``,
``task``, ``sensors``, ``reward``, ``env``, ``wrappers``, ``expert``, ``replay``,
``agents``, ``amelpred``, ``train``, ``evaluate``, ``metrics``, ``stats``, ``report``.
"""

__version__ = "0.2.0"
