"""The scripted expert's success rate per task variant: is each variant still solvable?

The expert (``jaxogn.envs.expert``) reads the true (current) target position; it is
blind to obstacles and knows nothing of the wind or the randomised vehicle (the PID's
integrators absorb them). Every target of the task x ``--trials`` episodes of up to
``--seconds`` of simulated time, one ``vmap`` of episodes in one ``lax.scan``; SR is
the fraction that ends in success, with the causes of the others.

    python -m benchmarks.expert_variants --task paper,wind,moving-target --trials 2
"""

from __future__ import annotations

import math
import sys

import jax
import jax.numpy as jnp
import numpy as np

from benchmarks.common import base_parser, machine_info, markdown_table, str_list, write_json
from jaxogn import env
from jaxogn.config import TASK_PRESETS, task_preset
from jaxogn.env import CAUSE, CAUSES, EnvParams
from jaxogn.envs.expert import expert_action
from jaxogn.task.params import make_task

COLUMNS = (
    ("task", "task", "s"),
    ("episodes", "episodes", "d"),
    ("sr", "expert SR", ".3f"),
    ("mean_time_s", "mean time to success s", ".1f"),
    ("failures", "failure causes", "s"),
)


def expert_outcomes(params: EnvParams, trials: int, seconds: float, seed: int = 0):
    """(cause index, end time s) of the expert's first episode per target and trial,
    each (targets * trials,); an episode still running after ``seconds`` is 'running'."""
    n_targets = np.asarray(params.task.targets).shape[0]
    steps = math.ceil(seconds / (params.k_min * params.control_period))
    index = jnp.repeat(jnp.arange(n_targets), trials)
    keys = jax.random.split(jax.random.key(seed), n_targets * trials)

    def episode(target_index, key):
        reset_key, run_key = jax.random.split(key)
        _, state = env.reset_to_target(params, target_index, reset_key)

        def body(carry, key):
            state, ended, cause, end_time = carry
            _, new, _, terminated, truncated, info = env.step(
                key, state, expert_action(params, state), params
            )
            live = ~ended & (new.time <= seconds)
            state = jax.tree.map(lambda a, b: jnp.where(live, a, b), new, state)
            cause = jnp.where(live, info["cause"], cause)
            end_time = jnp.where(live, new.time, end_time)
            return (state, ended | (live & (terminated | truncated)), cause, end_time), None

        carry = (state, jnp.bool_(False), jnp.int32(CAUSE["running"]), jnp.float32(0.0))
        _, _, cause, end_time = jax.lax.scan(body, carry, jax.random.split(run_key, steps))[0]
        return cause, end_time

    cause, end_time = jax.jit(jax.vmap(episode))(index, keys)
    return np.asarray(cause), np.asarray(end_time)


def measure(task: str, trials: int, seconds: float) -> dict:
    """The expert's SR on task preset ``task``."""
    params = EnvParams(task=make_task(task_preset(task)))
    cause, end_time = expert_outcomes(params, trials, seconds)
    success = cause == CAUSE["success"]
    counts = {CAUSES[c]: int(np.sum(cause == c)) for c in np.unique(cause[~success])}
    return {
        "task": task,
        "episodes": int(cause.size),
        "sr": float(np.mean(success)),
        "mean_time_s": float(np.mean(end_time[success])) if success.any() else float("nan"),
        "failures": ", ".join(f"{k} {v}" for k, v in counts.items()) or "-",
    }


def main(argv=None) -> dict:
    parser = base_parser(__doc__.splitlines()[0])
    parser.add_argument("--task", type=str_list, default=list(TASK_PRESETS))
    parser.add_argument("--trials", type=int, default=2, help="episodes per target")
    parser.add_argument("--seconds", type=float, default=30.0, help="simulated time budget")
    args = parser.parse_args(argv)
    if args.quick:
        args.trials, args.seconds = 1, 20.0
    unknown = sorted(set(args.task) - set(TASK_PRESETS))
    if unknown:
        parser.error(f"unknown task(s) {unknown}; choose from {', '.join(TASK_PRESETS)}")
    info = machine_info()
    print(f"# scripted expert per task variant on {info['device']} ({info['cpu']})")
    rows = []
    for task in args.task:
        rows.append(measure(task, args.trials, args.seconds))
        print(markdown_table(rows[-1:], COLUMNS).splitlines()[-1], flush=True)
    payload = {
        "benchmark": "expert_variants",
        "machine": info,
        "config": {"tasks": args.task, "trials": args.trials, "seconds": args.seconds},
        "results": rows,
        "notes": [],
    }
    write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(sys.argv[1:])
