"""Complexity of a method: parameters and Dense-layer MACs, counted from the actual
initialised parameter pytrees (via ``jax.eval_shape``: no arrays are allocated).

Counting as in the paper: *learning* = every network held during training (targets
included; SAC's scalar temperature is not a network and is left out); *evaluation* =
what the policy runs, as the representation and the algorithm declare it
(``eval_modules``, ``eval_groups``): encoder + actor + the first Q network (DQN:
encoder + Q-network). MACs are the
multiply-accumulates of the Dense layers (``in x out`` per kernel, per sample).
"""

from __future__ import annotations

import jax
import numpy as np

from jaxogn.agents import make_agent
from jaxogn.analysis.tables import markdown_table, thousands
from jaxogn.config import TrainConfig, make_config
from jaxogn.methods import cost_methods
from jaxogn.training.environments import env_params


def _count(tree, first_of_twin: bool = False) -> tuple[int, int]:
    """(params, MACs) of a param pytree; ``first_of_twin`` keeps critic 0 of a twin."""
    params = macs = 0
    for path, leaf in jax.tree_util.tree_flatten_with_path(tree)[0]:
        names = [getattr(p, "key", None) for p in path]
        shape = tuple(leaf.shape)[1:] if first_of_twin and "twin" in names else tuple(leaf.shape)
        size = int(np.prod(shape))
        params += size
        if names[-1] == "kernel":
            macs += size
    return params, macs


def complexity(config: TrainConfig) -> dict:
    """Learning and evaluation params and MACs of ``config``'s method."""
    env = env_params(config)
    agent = make_agent(config.agent, config.repr, env.obs_dim, env.action_dim, config.num_envs)
    state = jax.eval_shape(agent.init, jax.random.PRNGKey(0))
    params, target = state.params, state.target
    learning = [
        params["critic"],
        target["critic"],
        params["repr"],
        target["repr"],
        params.get("actor", {}),
        target.get("actor", {}),
    ]
    encoder = {k: params["repr"][k] for k in agent.repr.eval_modules}
    learn_p, learn_m = np.sum([_count(t) for t in learning], axis=0)
    eval_parts = [
        _count(encoder),
        *(_count(params[g], first_of_twin=True) for g in agent.algo.eval_groups),
    ]
    eval_p, eval_m = np.sum(eval_parts, axis=0)
    return {
        "method": config.method,
        "learning_params": int(learn_p),
        "learning_macs": int(learn_m),
        "eval_params": int(eval_p),
        "eval_macs": int(eval_m),
    }


def paper_table(observation: str = "ts") -> list[dict]:
    """Rows for every method of the paper's table (defaults of the spec), then those of
    representations registered beside the paper's (``methods.cost_methods``)."""
    return [
        complexity(make_config(m.algo, m.repr, "paper", observation=observation))
        for m in cost_methods()
    ]


def format_table(rows: list[dict]) -> str:
    """Markdown table of complexity rows (thousands separated by spaces)."""
    header = ["method", "learning params", "learning MACs", "evaluation params", "evaluation MACs"]
    keys = ("learning_params", "learning_macs", "eval_params", "eval_macs")
    body = [[r["method"], *(thousands(r[k]) for k in keys)] for r in rows]
    return markdown_table(header, body, align="l" + "r" * len(keys))
