"""The env step at one env per seed: XLA's physics versus one Pallas kernel per agent step.

For two shapes, the training shape (``--seeds`` seeds x 1 env, ``jaxogn.envs.wrappers.step``
vmapped over both, auto-reset on) and one env alone (no vmap), times a jitted
``lax.scan`` of ``--steps`` agent steps of uniform random actions for the variants

* ``default``: ``EnvParams()`` (physics steps unrolled on accelerators, looped on the CPU),
* ``unroll_periods``: ``EnvParams(unroll_periods=True)`` (the whole agent step unrolled),
* ``pallas``: ``EnvParams(rollout="pallas")`` (``jaxogn.sim.pallas_kernel``: one kernel per
  agent step; Pallas interpret mode on the CPU, so only a functional check there),

compile time apart, one warm-up call, then the median of ``--repeats`` calls (each ended
by ``jax.block_until_ready``), and counts the kernels XLA launches per loop iteration in
the optimised HLO (``benchmarks.train_profile.count_kernels``). A third shape times
``env.hold_action`` alone at one env (random commands and k, no reward, observation or
reset), the part the Pallas kernel replaces.

    python -m benchmarks.env_kernel_probe --steps 500 --out env_kernel_probe.json
    python -m benchmarks.env_kernel_probe --steps 5 --repeats 1   # CPU smoke run
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp

from benchmarks.common import compile_aot, machine_info, markdown_table, time_calls, write_json
from benchmarks.train_profile import count_kernels
from jaxogn import env
from jaxogn.env import EnvParams
from jaxogn.envs import wrappers

VARIANTS = {
    "default": {},
    "unroll_periods": {"unroll_periods": True},
    "pallas": {"rollout": "pallas"},
}
COLUMNS = (
    ("shape", "shape", "s"),
    ("variant", "variant", "s"),
    ("compile_s", "compile s", ".1f"),
    ("us_per_step", "us / agent step", ",.1f"),
    ("speedup", "vs default", ".2f"),
    ("kernels", "loop-body kernels", "d"),
)


def rollout_fn(params: EnvParams, batch: tuple[int, ...], steps: int):
    """``(key, state) -> (state, total reward)``: ``steps`` auto-reset agent steps of
    uniform random actions for a state with leading batch shape ``batch`` (() or
    (seeds, envs)); the step is vmapped once per batch axis."""
    step = wrappers.step
    for _ in batch:
        step = jax.vmap(step, in_axes=(0, 0, 0, None))

    def one(state, key):
        k_act, k_step = jax.random.split(key)
        actions = jax.random.uniform(k_act, (*batch, 4), minval=-1.0, maxval=1.0)
        keys = jax.random.split(k_step, batch) if batch else k_step
        _, state, reward, *_ = step(keys, state, actions, params)
        return state, reward.sum()

    def rollout(key, state):
        state, rewards = jax.lax.scan(one, state, jax.random.split(key, steps))
        return state, rewards.sum()

    return rollout


def initial_state(params: EnvParams, batch: tuple[int, ...]):
    """Auto-reset states with leading batch shape ``batch``."""
    reset = wrappers.reset
    for _ in batch:
        reset = jax.vmap(reset, in_axes=(0, None))
    key = jax.random.PRNGKey(0)
    keys = jax.random.split(key, batch) if batch else key
    return jax.jit(lambda k: reset(k, params)[1])(keys)


def hold_action_fn(params: EnvParams, steps: int):
    """``(key, sim) -> sim``: ``steps`` calls of ``env.hold_action`` for one env with
    uniform random actions (scaled to PID commands) and k in [k_min, k_max]."""

    def one(sim, key):
        k_act, k_per = jax.random.split(key)
        action = jax.random.uniform(k_act, (4,), minval=-1.0, maxval=1.0)
        command = action * jnp.asarray(params.task.action_scale)
        return env.hold_action(params, sim, command, env.draw_periods(k_per, params)), None

    def rollout(key, sim):
        return jax.lax.scan(one, sim, jax.random.split(key, steps))[0]

    return rollout


def measure(shape: str, batch, variant: str, steps: int, repeats: int) -> dict:
    """One probe point (``batch`` None: ``env.hold_action`` alone at one env): compile and
    run times, per-agent-step time and kernel counts."""
    params = EnvParams(**VARIANTS[variant])
    key = jax.random.PRNGKey(1)
    if batch is None:
        fn, state = hold_action_fn(params, steps), env.initial_sim(params)
    else:
        fn, state = rollout_fn(params, batch, steps), initial_state(params, batch)
    compiled, compile_s = compile_aot(jax.jit(fn), key, state)
    timing, _ = time_calls(compiled, key, state, repeats=repeats)
    kernels = count_kernels(compiled.as_text())
    return {
        "shape": shape,
        "batch": None if batch is None else list(batch),
        "variant": variant,
        "steps": steps,
        "compile_s": compile_s,
        "median_s": timing.median_s,
        "min_s": timing.min_s,
        "times_s": list(timing.times_s),
        "us_per_step": timing.median_s / steps * 1e6,
        "kernels": sum(kernels.values()),
        "kernel_counts": kernels,
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--steps", type=int, default=500, help="agent steps per timed call")
    p.add_argument("--repeats", type=int, default=3, help="timed repeats (median kept)")
    p.add_argument("--seeds", type=int, default=5, help="seeds of the training shape")
    p.add_argument("--variants", default=",".join(VARIANTS), help="comma-separated variants")
    p.add_argument("--out", default=None, help="write the results as JSON to this path")
    args = p.parse_args(argv)
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    unknown = set(variants) - set(VARIANTS)
    if unknown or args.steps < 1 or args.repeats < 1 or args.seeds < 1:
        p.error(f"need known variants ({', '.join(VARIANTS)}) and positive sizes")
    shapes = {
        f"{args.seeds} seeds x 1 env": (args.seeds, 1),
        "1 env": (),
        "hold_action, 1 env": None,
    }
    rows = []
    for shape, batch in shapes.items():
        base = None
        for variant in variants:
            row = measure(shape, batch, variant, args.steps, args.repeats)
            base = row["median_s"] if variant == "default" else base
            if base is not None:
                row["speedup"] = base / row["median_s"]
            rows.append(row)
            print(markdown_table([row], COLUMNS).splitlines()[-1], flush=True)
    notes = [
        "us / agent step: median call time / --steps (one agent step = k_max = 7 control "
        "periods of 16 physics steps run, the ones past the drawn k masked).",
        "loop-body kernels: launching instructions in the while-loop bodies of the "
        "optimised HLO (the Pallas kernel is one custom-call).",
    ]
    if jax.default_backend() == "cpu":
        notes.append("CPU: the Pallas kernel runs in interpret mode (a functional check only).")
    print()
    print(markdown_table(rows, COLUMNS))
    print("\n".join(f"- {note}" for note in notes))
    write_json(
        args.out,
        {"machine": machine_info(), "steps": args.steps, "results": rows, "notes": notes},
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
