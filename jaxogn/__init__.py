"""jaxogn: end-to-end vectorised JAX training for Crazyflie object-goal navigation.

Public modules (pure functions over pytrees; the README's "Layout" says what each
room may import):

- ``jaxogn.sim.physics``: the physics, written once (component form);
  ``jaxogn.sim.pallas_kernel``: its executor as one GPU kernel per agent step.
- ``jaxogn.sim.vehicle``, ``jaxogn.sim.dynamics``, ``jaxogn.sim.mjx_backend``: the
  vehicle, its rigid body, MuJoCo XLA.
- ``jaxogn.pid``: the firmware's cascaded PID.
- ``jaxogn.task.params``, ``jaxogn.task.sensors``, ``jaxogn.task.reward``: the task.
- ``jaxogn.env``: the OGN env (reset/step); ``jaxogn.envs.wrappers``,
  ``jaxogn.envs.expert``, ``jaxogn.envs.gym_env``: its front ends.
- ``jaxogn.amelpred``, ``jaxogn.representations``: state representations.
- ``jaxogn.agents``: DQN, TD3, SAC; ``jaxogn.replay``: the replay buffer.
- ``jaxogn.training``: ``trainer`` (``make_train``), ``evaluate``, ``metrics``, ``sweep``.
- ``jaxogn.analysis``: ``stats``, ``report``, ``figures``, ``cost``, ``render``.
- ``jaxogn.experiment``: run directories, the runner, the paper's grid.
- ``jaxogn.export``: policies for deployment.
- ``jaxogn.methods``, ``jaxogn.config``: names and configuration.

The top level holds the Python API, loaded on first use: ``jaxogn.make`` (the env in
gymnax's interface, ``jaxogn.envs.gymnax_style``), ``jaxogn.train`` (train a config
into a run directory, get its evaluation summaries: ``jaxogn.api``) and
``jaxogn.Policy`` (one seed of a run as a policy: ``jaxogn.policy``).

Importing the package registers the gymnasium ids ``jaxogn/OGN-v0`` and
``jaxogn/OGN-TC-v0`` (``jaxogn.envs.registration``).
"""

import importlib
from typing import TYPE_CHECKING

from jaxogn.envs.registration import register as _register_gymnasium_ids
from jaxogn.version import __version__

if TYPE_CHECKING:  # what type checkers see of the names loaded on first use
    from jaxogn.api import EvalSummary as EvalSummary
    from jaxogn.api import TrainResult as TrainResult
    from jaxogn.api import train as train
    from jaxogn.envs.gymnax_style import make as make
    from jaxogn.policy import Policy as Policy


#: Top-level names -> the module that defines them (imported on first use, so that
#: ``import jaxogn`` stays light).
_API = {
    "make": "jaxogn.envs.gymnax_style",
    "train": "jaxogn.api",
    "TrainResult": "jaxogn.api",
    "EvalSummary": "jaxogn.api",
    "Policy": "jaxogn.policy",
}
__all__ = ["__version__", *_API]


def __getattr__(name: str):
    if name in _API:
        return getattr(importlib.import_module(_API[name]), name)
    raise AttributeError(f"module 'jaxogn' has no attribute {name!r}")


_register_gymnasium_ids()
