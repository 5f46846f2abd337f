"""Complexity of a method: parameters and Dense-layer MACs, counted from the actual
initialised parameter pytrees (via ``jax.eval_shape``: no arrays are allocated).

Counting as in the paper: *learning* = every network held during training (targets
included; SAC's scalar temperature is not a network and is left out); *evaluation* =
encoder + actor + the first Q network (DQN: encoder + Q-network). MACs are the
multiply-accumulates of the Dense layers (``in x out`` per kernel, per sample).
"""

from __future__ import annotations

import jax
import numpy as np

from jaxogn.agents import make_agent
from jaxogn.config import TrainConfig, make_config
from jaxogn.task.params import NUM_DISCRETE_ACTIONS
from jaxogn.task.sensors import OBS_DIMS

#: The configurations of the paper's complexity table (O_TS), in its order.
PAPER_METHODS = (
    ("dqn", "none"),
    ("dqn", "amelpred-det"),
    ("dqn", "amelpred-sto"),
    ("sac", "none"),
    ("sac", "spr"),
    ("sac", "amelpred-det"),
    ("sac", "amelpred-sto"),
    ("td3", "none"),
    ("td3", "spr"),
    ("td3", "amelpred-det"),
    ("td3", "amelpred-sto"),
    ("td3", "ni"),
)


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
    obs_dim = OBS_DIMS[config.observation]
    action_dim = NUM_DISCRETE_ACTIONS if config.agent.algo == "dqn" else 4
    agent = make_agent(config.agent, config.repr, obs_dim, action_dim, config.num_envs)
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
    encoder = params["repr"].get("encoder", {})
    learn_p, learn_m = np.sum([_count(t) for t in learning], axis=0)
    eval_parts = [
        _count(encoder),
        _count(params.get("actor", {})),
        _count(params["critic"], first_of_twin=True),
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
    """Rows for every method of the paper's table (defaults of the spec)."""
    return [
        complexity(make_config(algo, rep, "paper", observation=observation))
        for algo, rep in PAPER_METHODS
    ]


def format_table(rows: list[dict]) -> str:
    """Markdown table of complexity rows."""
    lines = [
        "| method | learning params | learning MACs | evaluation params | evaluation MACs |",
        "|---|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['method']} | {r['learning_params']:,} | {r['learning_macs']:,} | "
            f"{r['eval_params']:,} | {r['eval_macs']:,} |"
        )
    return "\n".join(lines).replace(",", " ")


def main(argv: list[str] | None = None) -> int:
    """``jaxogn cost [--obs ts|tc] [--json]``: print the table."""
    import argparse
    import json

    p = argparse.ArgumentParser(prog="jaxogn cost", description=__doc__.split("\n")[0])
    p.add_argument("--obs", choices=tuple(OBS_DIMS)[1:], default="ts")
    p.add_argument("--json", action="store_true", help="print JSON instead of markdown")
    args = p.parse_args(argv)
    rows = paper_table(args.obs)
    print(json.dumps(rows, indent=2) if args.json else format_table(rows))
    return 0
