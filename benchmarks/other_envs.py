"""AmelPred on another environment: TD3, TD3-AmelPredSto and SAC-AmelPredSto on a Brax
task (default ``brax:inverted_pendulum``), all seeds of a method in one compiled program,
with learning curves (episodic return of the deterministic policy) and wall time.

Per method: ``make_train`` on the env (the paper preset's agents and AmelPred settings,
1 env per seed, ``--evals`` chunks each followed by an evaluation of ``--episodes``
episodes per seed), init, chunk and evaluation compiled apart (``compile_s``), then
every chunk and evaluation timed with its results fetched (``wall_s``: what
``jaxogn train`` spends after compiling, minus files and checkpoints). The return of
the uniform random policy on the same env (``--episodes`` x seeds episodes) is the
floor the curves must leave. Meant for a GPU; see ``results/other-envs/README.md``.

    python -m benchmarks.other_envs --out results/other-envs/inverted_pendulum.json
    python -m benchmarks.other_envs --env brax:hopper --steps 1000000 --out hopper.json
    python -m benchmarks.other_envs --quick    # tiny, any machine (a gymnax env)
"""

from __future__ import annotations

import argparse
import sys
import time

import jax
import numpy as np

from benchmarks.common import compile_aot, machine_info, str_list, write_json
from jaxogn.config import make_config
from jaxogn.training.evaluate import episode_returns, random_policy
from jaxogn.training.trainer import make_train

METHODS = ("td3:none", "td3:amelpred-sto", "sac:amelpred-sto")
DEFAULT_ENV = "brax:inverted_pendulum"
#: --quick: Pendulum-v1 (gymnax, no Brax needed), smoke-size nets.
QUICK = dict(env="gymnax:Pendulum-v1", steps=400, seeds=2, evals=2, episodes=2, learning_starts=100)


def method_config(env: str, algo: str, rep: str, args, quick: bool):
    """The run of one method: ``args.steps`` per seed in ``args.evals`` chunks, an
    evaluation after each; the paper preset's agents (quick: the smoke preset's)."""
    return make_config(
        algo,
        rep,
        "smoke" if quick else "paper",
        env=env,
        num_seeds=args.seeds,
        total_steps=args.steps,
        chunk_steps=args.steps // args.evals,
        learning_starts=args.learning_starts,
        buffer_capacity=min(args.buffer, args.steps),
        eval_chunks=tuple(range(1, args.evals + 1)),
        eval_trials=args.episodes,
    )


def train_method(config) -> dict:
    """One method's curves and timings (see the module docstring)."""
    trainer = make_train(config)
    start = time.perf_counter()
    state = jax.block_until_ready(trainer.init())
    init_s = time.perf_counter() - start
    chunk, chunk_compile_s = compile_aot(trainer.chunk, state)
    evaluate, eval_compile_s = compile_aot(trainer.evaluate, state)
    curve = {"step": [], "eval_return": [], "eval_length": [], "train_return": []}
    start = time.perf_counter()
    for index in range(1, config.num_chunks + 1):
        state, logs = chunk(state)
        logs = jax.device_get(logs)
        summary = trainer.evaluation.summarise(jax.device_get(evaluate(state)), trainer.env)
        curve["step"].append(index * config.chunk_steps)
        curve["train_return"].append(np.asarray(logs["episode_return"]).tolist())
        curve["eval_return"].append(summary["return"].tolist())
        curve["eval_length"].append(summary["length"].tolist())
        print(
            f"  {config.method} step {curve['step'][-1]:,}: return "
            f"{np.mean(summary['return']):.1f} +/- {np.std(summary['return']):.1f}",
            flush=True,
        )
    wall_s = time.perf_counter() - start
    final = np.asarray(curve["eval_return"][-1])
    return {
        "method": config.method,
        "algo": config.agent.algo,
        "repr": config.repr.kind,
        "init_s": init_s,
        "compile_s": chunk_compile_s + eval_compile_s,
        "wall_s": wall_s,
        "steps_per_s": config.total_steps * config.num_seeds / wall_s,
        "final_return_mean": float(final.mean()),
        "final_return_std": float(final.std()),
        "curve": curve,
        "config": config.to_dict(),
    }


def random_return(config) -> dict:
    """Mean and std of the uniform random policy's return, ``eval_trials`` x seeds
    episodes of the env's episode limit."""
    trainer = make_train(config)
    env, params = trainer.environment, trainer.env
    episodes = config.eval_trials * config.num_seeds
    run = jax.jit(
        lambda key: episode_returns(
            env, params, random_policy(env.action), key, episodes, env.max_episode_steps
        )
    )
    returns = np.asarray(run(jax.random.PRNGKey(config.seed))["return"])
    return {"mean": float(returns.mean()), "std": float(returns.std()), "episodes": episodes}


def run(env: str, methods, args, quick: bool) -> dict:
    """Every method on ``env``; returns the JSON payload."""
    info = machine_info()
    print(f"# {env}: {', '.join(methods)} x {args.seeds} seeds on {info['device']}", flush=True)
    configs = []
    for method in methods:
        algo, _, rep = method.partition(":")
        configs.append(method_config(env, algo, rep or "none", args, quick))
    floor = random_return(configs[0])
    print(f"  uniform random policy: return {floor['mean']:.1f} +/- {floor['std']:.1f}")
    results = [train_method(config) for config in configs]
    return {
        "benchmark": "other_envs",
        "machine": info,
        "config": {
            "env": env,
            "methods": list(methods),
            "seeds": args.seeds,
            "steps": args.steps,
            "evals": args.evals,
            "episodes": args.episodes,
            "quick": quick,
        },
        "random_policy": floor,
        "results": results,
        "notes": [
            "eval_return: mean return of --episodes deterministic-policy episodes per seed "
            "(one list entry per seed) after each chunk; train_return: mean return of the "
            "training episodes (exploring) that ended in the chunk",
            "compile_s: chunk + evaluation compilation; wall_s: every chunk and "
            "evaluation after compiling, results fetched to the host",
        ],
    }


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=None, help="write the results as JSON to this path")
    parser.add_argument(
        "--quick", action="store_true", help="a tiny run on gymnax Pendulum-v1 (any machine)"
    )
    parser.add_argument("--env", default=DEFAULT_ENV, help=f"env (default {DEFAULT_ENV})")
    parser.add_argument(
        "--methods",
        type=str_list,
        default=list(METHODS),
        help=f"ALGO:REPR,... (default {','.join(METHODS)})",
    )
    parser.add_argument("--seeds", type=int, default=5, help="seeds per method (default 5)")
    parser.add_argument(
        "--steps", type=int, default=100_000, help="env steps per seed (default 100 000)"
    )
    parser.add_argument("--evals", type=int, default=20, help="evaluations (default 20)")
    parser.add_argument(
        "--episodes", type=int, default=10, help="episodes per seed and evaluation (default 10)"
    )
    parser.add_argument(
        "--learning-starts", type=int, default=10_000, help="random steps (default 10 000)"
    )
    parser.add_argument(
        "--buffer", type=int, default=1_000_000, help="replay capacity per seed (default 1M)"
    )
    args = parser.parse_args(argv)
    if args.quick:
        for name, value in QUICK.items():
            setattr(args, name, value)
    if min(args.seeds, args.steps, args.evals, args.episodes) < 1 or args.steps % args.evals:
        parser.error("seeds, steps, evals and episodes must be >= 1, steps a multiple of evals")
    payload = run(args.env, args.methods, args, args.quick)
    write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(sys.argv[1:])
