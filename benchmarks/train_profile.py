"""Where the time of one training iteration goes, at the paper's shape (1 env per seed).

Times, each as a jitted ``lax.scan`` of ``--iters`` steps (median of repeats, compile
separate): the env step alone (5 envs, auto-reset, random actions) for the physics
unrolling variants; one agent update alone (5 vmapped seeds, fixed batch); and a
whole train chunk (act, env step, buffer add, update). Also counts the kernels XLA
emits per loop iteration (fusions, library calls) from the optimised HLO, the
number that bounds a launch-latency-bound loop.

    python -m benchmarks.train_profile --iters 2000 --out profile.json
"""

from __future__ import annotations

import argparse
import dataclasses
import re
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from benchmarks.common import machine_info, markdown_table, write_json
from jaxogn import replay
from jaxogn.config import make_config
from jaxogn.envs import wrappers
from jaxogn.training.trainer import make_train

LAUNCHING_OPS = (
    "fusion",
    "custom-call",
    "dot",
    "convolution",
    "scatter",
    "gather",
    "sort",
    "reduce",
    "copy",
    "dynamic-update-slice",
    "dynamic-slice",
    "conditional",
    "while",
    "all-reduce",
    "all-gather",
)
INSTRUCTION = re.compile(r"^\s*(?:ROOT\s+)?%\S+\s*=\s*.*?\s([a-z][a-z\-]*)\(")


def count_kernels(hlo_text: str) -> dict[str, int]:
    """Instructions that launch work in the while-loop bodies of optimised HLO text
    (what runs every loop iteration; the insides of fusions are not counted)."""
    computations: dict[str, list[str]] = {}
    name = None
    for line in hlo_text.splitlines():
        head = re.match(r"^(?:ENTRY\s+)?%([\w.\-]+)\s.*\{\s*$", line)
        if head:
            name = head.group(1)
            computations[name] = []
        elif line.startswith("}"):
            name = None
        elif name is not None:
            computations[name].append(line)
    bodies = set(re.findall(r"body=%([\w.\-]+)", hlo_text))
    counts: dict[str, int] = {}
    for body in bodies:
        for line in computations.get(body, []):
            m = INSTRUCTION.match(line)
            if m and m.group(1) in LAUNCHING_OPS:
                counts[m.group(1)] = counts.get(m.group(1), 0) + 1
    return counts


def timed(fn, *args, repeats: int = 3):
    """(compile s, median run s, compiled) of ``jax.jit(fn)(*args)``."""
    t0 = time.perf_counter()
    compiled = jax.jit(fn).lower(*args).compile()
    compile_s = time.perf_counter() - t0
    jax.block_until_ready(compiled(*args))
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        runs.append(time.perf_counter() - t0)
    return compile_s, float(np.median(runs)), compiled


def env_only(trainer, iters, seeds, unroll, unroll_periods):
    params = trainer.env.replace(unroll=unroll, unroll_periods=unroll_periods)
    keys = jax.random.split(jax.random.PRNGKey(0), seeds)
    obs, state = jax.vmap(wrappers.reset, in_axes=(0, None))(keys, params)

    def run(state, key):
        def body(s, k):
            ks = jax.random.split(k, 2 * seeds)
            a = jax.vmap(lambda kk: jax.random.uniform(kk, (4,), minval=-1, maxval=1))(ks[:seeds])
            _, s, r, *_ = jax.vmap(wrappers.step, in_axes=(0, 0, 0, None))(ks[seeds:], s, a, params)
            return s, r

        return jax.lax.scan(body, state, jax.random.split(key, iters))

    return timed(run, state, jax.random.PRNGKey(1))


def update_only(trainer, iters):
    state = trainer.init()
    seeds = state.seeds
    batch = jax.vmap(lambda b, k: replay.sample(b, k, trainer.config.agent.batch_size))(
        seeds.buffer, jax.random.split(jax.random.PRNGKey(2), trainer.config.num_seeds)
    )

    def run(agent, key):
        def body(a, inputs):
            u, k = inputs
            a, m = jax.vmap(trainer.agent.update, in_axes=(0, 0, 0, None))(
                a, batch, jax.random.split(k, trainer.config.num_seeds), u
            )
            return a, m["critic_loss"]

        return jax.lax.scan(body, agent, (jnp.arange(iters), jax.random.split(key, iters)))

    return timed(run, seeds.agent, jax.random.PRNGKey(3))


#: Train-loop variants of the chunk part: (loop, EnvParams changes).
CHUNK_VARIANTS = {
    "ref": ("reference", {}),
    "fused": ("fused", {}),
    "fused-pallas": ("fused", {"rollout": "pallas"}),
    "ref-jax": ("reference", {"rollout": "jax"}),
    "fused-jax": ("fused", {"rollout": "jax"}),
}


def chunk(trainer, iters, loop: str, env_changes: dict):
    """One steady-state chunk (learning from the first iteration) of ``iters``
    iterations, as one compiled block."""
    cfg = dataclasses.replace(
        trainer.config,
        chunk_steps=iters,
        total_steps=iters * 2,
        learning_starts=0,
        eval_chunks=(2,),
    )
    t = make_train(cfg, loop=loop, block_iterations=iters)
    t = dataclasses.replace(t, env=t.env.replace(**env_changes))
    state = t.init()
    return timed(t._block, state)


def _row(part, variant, compile_s, us, kernels):
    return {
        "part": part,
        "variant": variant,
        "compile": compile_s,
        "us": us,
        "kernels": sum(kernels.values()),
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--iters", type=int, default=2000)
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--methods", default="td3:none,td3:amelpred-sto")
    p.add_argument("--variants", default="loop,substeps,all")
    p.add_argument("--parts", default="env,update,chunk")
    p.add_argument(
        "--chunk-variants",
        default="ref,fused",
        help=f"train-loop variants of the chunk: {', '.join(CHUNK_VARIANTS)}",
    )
    p.add_argument("--out", default=None)
    p.add_argument(
        "--hlo-dir", default=None, help="also write each measured program's optimised HLO here"
    )
    args = p.parse_args(argv)
    rows, results = [], []
    variants = {
        "auto": (None, False),
        "loop": (False, False),
        "substeps": (True, False),
        "all": (True, True),
    }
    base = make_train(make_config("td3", "none", "paper", num_seeds=args.seeds))
    parts = set(args.parts.split(","))
    for name in args.variants.split(",") if "env" in parts else ():
        c, run_s, compiled = env_only(base, args.iters, args.seeds, *variants[name])
        per = run_s / args.iters * 1e6
        kernels = count_kernels(compiled.as_text())
        results.append(
            {"part": "env", "variant": name, "compile_s": c, "us_per_iter": per, "kernels": kernels}
        )
        rows.append(_row("env step", name, c, per, kernels))
    for method in args.methods.split(","):
        algo, rep = method.split(":")
        trainer = make_train(make_config(algo, rep, "paper", num_seeds=args.seeds))
        jobs = [("update", "", lambda t=trainer: update_only(t, args.iters))]
        jobs += [
            ("chunk", v, lambda t=trainer, v=v: chunk(t, args.iters, *CHUNK_VARIANTS[v]))
            for v in args.chunk_variants.split(",")
        ]
        for part, variant, measure in jobs:
            if part not in parts:
                continue
            c, run_s, compiled = measure()
            per = run_s / args.iters * 1e6
            hlo = compiled.as_text()
            kernels = count_kernels(hlo)
            if args.hlo_dir:
                Path(args.hlo_dir).mkdir(parents=True, exist_ok=True)
                name = f"{part}_{method.replace(':', '-')}_{variant or 'alone'}.hlo.txt"
                (Path(args.hlo_dir) / name).write_text(hlo)
            results.append(
                {
                    "part": part,
                    "method": method,
                    "variant": variant,
                    "compile_s": c,
                    "us_per_iter": per,
                    "kernels": kernels,
                    "paper_protocol_s": per * 1e-6 * 450_000,
                }
            )
            rows.append(_row(part, f"{method} {variant}".strip(), c, per, kernels))
            print(f"{part} {method} {variant}: compile {c:.1f} s, {per:.1f} us/iter", flush=True)
    columns = [
        ("part", "part", "s"),
        ("variant", "variant", "s"),
        ("compile", "compile s", ".1f"),
        ("us", "us / iteration", ".1f"),
        ("kernels", "loop-body kernels", "d"),
    ]
    print(markdown_table(rows, columns))
    write_json(
        args.out,
        {"machine": machine_info(), "seeds": args.seeds, "iters": args.iters, "results": results},
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
