"""Run a policy exported by ``jaxogn export --format npz`` with NumPy alone.

This file imports nothing but numpy and json: copy it to the robot beside the .npz.

    policy = load_policy("policy.npz")
    action = policy(obs)  # obs (obs_dim,) or (N, obs_dim) -> (4,) / (N, 4) in [-1, 1]
    policy.meta           # metadata: observation layout, action scaling, layers
"""

import json

import numpy as np


def _layer_norm(x, scale, bias, eps):
    mean = x.mean(-1, keepdims=True)
    var = np.square(x - mean).mean(-1, keepdims=True)
    return (x - mean) / np.sqrt(var + eps) * scale + bias


#: op name -> f(x, weights, layer): the layer kinds an export's ``layers`` list uses.
OPS = {
    "dense": lambda x, w, a: x @ w[a["kernel"]] + w[a["bias"]],
    "relu": lambda x, w, a: np.maximum(x, 0.0),
    "leaky_relu": lambda x, w, a: np.where(x >= 0, x, a["slope"] * x),
    "elu": lambda x, w, a: np.where(x > 0, x, np.expm1(np.minimum(x, 0.0))),
    "tanh": lambda x, w, a: np.tanh(x),
    "layer_norm": lambda x, w, a: _layer_norm(x, w[a["scale"]], w[a["bias"]], a["eps"]),
    "argmax": lambda x, w, a: np.argmax(x, axis=-1),
}


def forward(layers, weights, obs):
    """Apply ``layers`` (list of dicts with key 'op') with ``weights`` (name -> array) to
    obs (..., obs_dim) float32: continuous actions (..., 4) in [-1, 1] or, for DQN,
    the discrete action index (...,)."""
    x = np.asarray(obs, np.float32)
    for layer in layers:
        x = OPS[layer["op"]](x, weights, layer)
    return x


def load_policy(path):
    """The policy of an exported .npz: ``policy(obs) -> action`` with ``policy.meta``."""
    with np.load(path, allow_pickle=False) as f:
        weights = {k: f[k] for k in f.files if k != "metadata"}
        meta = json.loads(str(f["metadata"]))

    def policy(obs):
        return forward(meta["layers"], weights, obs)

    policy.meta = meta
    return policy
