"""jaxogn: end-to-end vectorised JAX training for Crazyflie object-goal navigation.

Submodules (all pure functions over pytrees): ``vehicle``, ``dynamics``, ``pid``,
``task``, ``sensors``, ``reward``, ``env``, ``wrappers``, ``expert``, ``replay``,
``agents``, ``amelpred``, ``train``, ``evaluate``, ``metrics``, ``stats``, ``report``.
Importing the package registers the gymnasium ids ``jaxogn/OGN-v0`` and
``jaxogn/OGN-TC-v0`` (``jaxogn.envs.registration``).
"""

from jaxogn.envs.registration import register as _register_gymnasium_ids

__version__ = "0.1.0"

_register_gymnasium_ids()
