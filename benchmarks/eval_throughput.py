"""Evaluation throughput: wall time of the evaluation protocol (24 targets x 10 trials =
240 episodes per seed) for every seed of a trained-shape agent.

The agent's parameters are fresh (random): the protocol is one ``lax.scan`` over a fixed
horizon in which ended episodes are frozen but still computed, so its cost does not
depend on what the policy does, only on the network shapes. ``trainer.evaluate`` is
compiled apart (AOT), called once as a warm-up, then timed over ``--repeats`` calls.

    python -m benchmarks.eval_throughput --methods td3:amelpred-sto --seeds 1,5
"""

from __future__ import annotations

import sys

import jax

from benchmarks.common import (
    Budget,
    base_parser,
    int_list,
    machine_info,
    results_table,
    time_calls,
    write_json,
)
from benchmarks.train_throughput import (
    DEFAULT_ITERATIONS,
    bench_config,
    compiled,
    parse_methods,
    trainer_for,
)
from jaxogn.training.evaluate import horizon

COLUMNS = (
    ("method", "method", "s"),
    ("seeds", "seeds", "d"),
    ("episodes", "episodes", ","),
    ("compile_s", "compile s", ".1f"),
    ("median_s", "wall s", ".3f"),
    ("episodes_per_s", "episodes/s", ",.0f"),
    ("agent_steps_per_s", "agent steps/s", ",.0f"),
)


def measure(algo: str, rep: str, seeds: int, repeats: int, quick: bool, iterations: int) -> dict:
    """One evaluation-throughput point; ``iterations`` only picks the training
    benchmark's config (so that a suite run reuses its trainer and compiled init)."""
    config = bench_config(algo, rep, seeds, iterations, quick)
    trainer = trainer_for(config)
    state = jax.block_until_ready(trainer.init())
    evaluate, compile_s, _ = compiled(trainer, "evaluate", state)
    timing, _ = time_calls(evaluate, state, repeats=repeats)
    targets = len(trainer.env.task.targets)
    episodes = seeds * targets * config.eval_trials
    steps = horizon(trainer.env)
    return {
        "method": config.method,
        "algo": algo,
        "repr": rep,
        "seeds": seeds,
        "targets": targets,
        "trials": config.eval_trials,
        "episodes": episodes,
        "horizon": steps,
        "hidden": list(config.agent.hidden),
        "compile_s": compile_s,
        "median_s": timing.median_s,
        "min_s": timing.min_s,
        "times_s": list(timing.times_s),
        "episodes_per_s": episodes / timing.median_s,
        "agent_steps_per_s": episodes * steps / timing.median_s,
    }


def table(payload: dict) -> str:
    """The markdown table of a payload, with its notes."""
    return results_table(payload, COLUMNS)


def run(
    methods,
    seeds,
    repeats: int,
    quick: bool,
    budget: Budget | None = None,
    iterations: int | None = None,
) -> dict:
    """Every (method, seed count) point within the budget; returns the JSON payload."""
    budget = budget or Budget()
    iterations = iterations or DEFAULT_ITERATIONS[quick]
    info = machine_info()
    print(f"# evaluation throughput on {info['device']}, jax {info['jax']}")
    rows = []
    for algo, rep in methods:
        for n in seeds:
            predicted = 0.0
            if rows:
                last = rows[-1]
                predicted = last["compile_s"] + (1 + repeats) * last["median_s"] * n / last["seeds"]
            if not budget.allows(f"eval {algo}:{rep} x {n} seeds", predicted):
                continue
            rows.append(measure(algo, rep, n, repeats, quick, iterations))
    notes = budget.skipped + [
        "random parameters: the fixed-horizon protocol computes every step of every "
        "episode (ended ones frozen), so its cost depends on the network shapes only",
        "agent steps/s counts the fixed horizon (episodes x horizon), not only live steps",
    ]
    payload = {
        "benchmark": "eval_throughput",
        "machine": info,
        "config": {
            "methods": [list(m) for m in methods],
            "seeds": list(seeds),
            "repeats": repeats,
            "quick": quick,
        },
        "results": rows,
        "notes": notes,
    }
    print(table(payload))
    return payload


def main(argv=None) -> dict:
    parser = base_parser(__doc__.splitlines()[0])
    parser.add_argument("--methods", default="td3:amelpred-sto,td3:none")
    parser.add_argument("--seeds", type=int_list, default=int_list("1,5"))
    args = parser.parse_args(argv)
    if args.quick:
        args.methods, args.seeds, args.repeats = "td3:amelpred-sto", [1], 2
    try:
        methods = parse_methods(args.methods)
    except ValueError as e:
        parser.error(str(e))
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")
    payload = run(methods, args.seeds, args.repeats, args.quick)
    write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(sys.argv[1:])
