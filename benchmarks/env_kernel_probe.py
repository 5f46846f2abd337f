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

``--task`` names task presets (``jaxogn.config.TASK_PRESETS``), each probed in turn. A
task that draws a vehicle per episode (``randomised``) gives ``hold_action`` one drawn
vehicle (``VehicleDraw``) as a traced argument, as the env step does, so that the drawn
parameters reach the Pallas kernel as per-lane inputs rather than baked constants.

    python -m benchmarks.env_kernel_probe --steps 500 --out env_kernel_probe.json
    python -m benchmarks.env_kernel_probe --steps 5 --repeats 1   # CPU smoke run
    python -m benchmarks.env_kernel_probe --variants pallas --task paper,randomised
    JAX_PLATFORMS=cpu python -m benchmarks.env_kernel_probe --target h100   # counts only

``--target h100`` compiles each point for an H100 that is not here
(``benchmarks.gpu_target``) and counts its kernels, without timing.
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import time

import jax
import jax.numpy as jnp

from benchmarks import gpu_target
from benchmarks.common import compile_aot, machine_info, markdown_table, time_calls, write_json
from benchmarks.train_profile import count_kernels
from jaxogn import env
from jaxogn.config import TASK_PRESETS, task_preset
from jaxogn.env import EnvParams
from jaxogn.envs import wrappers
from jaxogn.task.params import make_task
from jaxogn.task.variants import VariantState

VARIANTS = {
    "default": {},
    "unroll_periods": {"unroll_periods": True},
    "pallas": {"rollout": "pallas"},
}
COLUMNS = (
    ("task", "task", "s"),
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
    """``(key, sim, draw) -> sim``: ``steps`` calls of ``env.hold_action`` for one env
    with uniform random actions (scaled to PID commands) and k in [k_min, k_max];
    ``draw`` (a traced ``VehicleDraw``, or None for ``params.vehicle``) flies."""

    def rollout(key, sim, draw):
        p = env.episode_params(params, VariantState(vehicle=draw))

        def one(sim, key):
            k_act, k_per = jax.random.split(key)
            action = jax.random.uniform(k_act, (4,), minval=-1.0, maxval=1.0)
            command = action * jnp.asarray(p.task.action_scale)
            return env.hold_action(p, sim, command, env.draw_periods(k_per, p)), None

        return jax.lax.scan(one, sim, jax.random.split(key, steps))[0]

    return rollout


def measure(
    shape: str, batch, variant: str, steps: int, repeats: int, mesh=None, task: str = "paper"
) -> dict:
    """One probe point of task preset ``task`` (``batch`` None: ``env.hold_action`` alone
    at one env): compile and run times, per-agent-step time and kernel counts; for
    ``mesh`` (a compile-only GPU, ``gpu_target``) the compile and the counts alone
    (times NaN)."""
    params = EnvParams(task=make_task(task_preset(task)), **VARIANTS[variant])
    key = jax.random.PRNGKey(1)
    if batch is None:  # the episode's vehicle, drawn by a reset (None: the nominal one)
        vehicle = initial_state(params, ()).env.variant.vehicle
        fn, args = hold_action_fn(params, steps), (env.initial_sim(params), vehicle)
    else:
        fn, args = rollout_fn(params, batch, steps), (initial_state(params, batch),)
    if mesh is None:
        compiled, compile_s = compile_aot(jax.jit(fn), key, *args)
        timing, _ = time_calls(compiled, key, *args, repeats=repeats)
        times = list(timing.times_s)
    else:
        start = time.perf_counter()
        compiled = gpu_target.compile_for(mesh, fn, key, *args)
        compile_s, times = time.perf_counter() - start, [float("nan")]
    kernels = count_kernels(compiled.as_text())
    return {
        "task": task,
        "shape": shape,
        "batch": None if batch is None else list(batch),
        "variant": variant,
        "steps": steps,
        "compile_s": compile_s,
        "median_s": statistics.median(times),
        "min_s": min(times),
        "times_s": times,
        "us_per_step": statistics.median(times) / steps * 1e6,
        "kernels": sum(kernels.values()),
        "kernel_counts": kernels,
    }


def _points(shape: str, batch, variants: list[str], args, mesh, task: str) -> list[dict]:
    """The probe points of one task and shape, each variant's speedup against
    ``default``."""
    rows, base = [], None
    for variant in variants:
        row = measure(shape, batch, variant, args.steps, args.repeats, mesh, task)
        base = row["median_s"] if variant == "default" else base
        if base is not None:
            row["speedup"] = base / row["median_s"]
        rows.append(row)
        print(markdown_table([row], COLUMNS).splitlines()[-1], flush=True)
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--steps", type=int, default=500, help="agent steps per timed call")
    p.add_argument("--repeats", type=int, default=3, help="timed repeats (median kept)")
    p.add_argument("--seeds", type=int, default=5, help="seeds of the training shape")
    p.add_argument("--variants", default=",".join(VARIANTS), help="comma-separated variants")
    p.add_argument(
        "--task", default="paper", help=f"comma-separated task presets ({', '.join(TASK_PRESETS)})"
    )
    p.add_argument(
        "--target",
        default=None,
        choices=gpu_target.targets(),
        help="compile for this GPU without one (JAX_PLATFORMS=cpu, jax's CUDA plugin) and "
        "count its kernels, no timing",
    )
    p.add_argument("--out", default=None, help="write the results as JSON to this path")
    args = p.parse_args(argv)
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    tasks = [t.strip() for t in args.task.split(",") if t.strip()]
    unknown = set(variants) - set(VARIANTS)
    if unknown or args.steps < 1 or args.repeats < 1 or args.seeds < 1:
        p.error(f"need known variants ({', '.join(VARIANTS)}) and positive sizes")
    if not tasks or set(tasks) - set(TASK_PRESETS):
        p.error(f"--task {args.task!r}: the task presets are {', '.join(TASK_PRESETS)}")
    shapes = {
        f"{args.seeds} seeds x 1 env": (args.seeds, 1),
        "1 env": (),
        "hold_action, 1 env": None,
    }
    mesh = gpu_target.compile_only_mesh(args.target) if args.target else None
    with gpu_target.traced_for_gpu() if mesh else contextlib.nullcontext():
        rows = [
            row
            for task in tasks
            for shape, batch in shapes.items()
            for row in _points(shape, batch, variants, args, mesh, task)
        ]
    notes = [
        "us / agent step: median call time / --steps (one agent step = k_max = 7 control "
        "periods of 16 physics steps run, the ones past the drawn k masked).",
        "loop-body kernels: launching instructions in the while-loop bodies of the "
        "optimised HLO (the Pallas kernel is one custom-call).",
    ]
    if mesh is not None:
        notes.append(f"compiled for {args.target} on this machine (no GPU): counts, no times.")
    elif jax.default_backend() == "cpu":
        notes.append("CPU: the Pallas kernel runs in interpret mode (a functional check only).")
    print()
    print(markdown_table(rows, COLUMNS))
    print("\n".join(f"- {note}" for note in notes))
    write_json(
        args.out,
        {
            "machine": machine_info(),
            "target": args.target,
            "steps": args.steps,
            "results": rows,
            "notes": notes,
        },
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
