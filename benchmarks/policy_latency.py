"""Policy latency for deployment: one observation to one action on the CPU, median and
p99 over many calls, for the jitted encoder + actor and for a NumPy-only export.

JAX path: the agent's deterministic ``act`` (online encoder, then actor; DQN: greedy
Q) for one observation, AOT-compiled for the CPU device (``jax.devices("cpu")``, also on
a GPU machine), called on a host NumPy observation, ended by ``jax.device_get`` of the
action. NumPy path: the library's export (``jaxogn.export.numpy_policy``, the forward
pass of ``jaxogn.export_numpy_loader``; no JAX on the call path). ONNX Runtime path: the
``jaxogn export --format onnx`` model of the same weights in an ``onnxruntime``
``InferenceSession`` on the CPU (one intra-op thread), one (1, obs_dim) input. Parameters
are random (``random_agent_state``): latency depends on the shapes only. The paper's
control period is 160 ms (5 Hz).

    python -m benchmarks.policy_latency --methods td3:amelpred-sto,sac:none,dqn:none
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable

import jax
import numpy as np

from benchmarks.common import (
    Budget,
    base_parser,
    compile_aot,
    machine_info,
    results_table,
    write_json,
)
from benchmarks.train_throughput import DEFAULT_ITERATIONS, bench_config, parse_methods, trainer_for
from jaxogn.agents import Agent, AgentState
from jaxogn.export import numpy_policy, onnx_model, policy_graph

CONTROL_PERIOD_MS = 160.0

COLUMNS = (
    ("method", "method", "s"),
    ("path", "path", "s"),
    ("compile_s", "compile s", ".2f"),
    ("median_us", "median us", ",.1f"),
    ("p99_us", "p99 us", ",.1f"),
    ("max_us", "max us", ",.0f"),
    ("calls", "calls", ","),
)


# --------------------------------------------------------------------- JAX path


def random_agent_state(agent: Agent, seed: int = 0) -> AgentState:
    """An ``AgentState`` shaped like ``agent.init``'s with random NumPy parameters
    (normal; kernels scaled by 1 / sqrt(fan-in), other parameters by 0.1) and zeros
    elsewhere, without compiling ``init``: latency depends on the shapes only."""
    rng = np.random.default_rng(seed)
    shapes = jax.eval_shape(agent.init, jax.random.PRNGKey(seed))

    def draw(s):
        scale = 1.0 / np.sqrt(s.shape[-2]) if len(s.shape) >= 2 else 0.1
        return (scale * rng.standard_normal(s.shape)).astype(s.dtype)

    zeros = jax.tree.map(lambda s: np.zeros(s.shape, s.dtype), shapes)
    return zeros.replace(params=jax.tree.map(draw, shapes.params))


def jax_policy(agent: Agent, state: AgentState, device) -> tuple[Callable, float]:
    """(obs (obs_dim,) -> action on the host, compile seconds): ``agent.act`` for one
    observation, AOT-compiled with ``state`` committed to ``device``."""
    state = jax.device_put(state.replace(target={}, opt_state={}), device)
    key = jax.random.PRNGKey(0)

    def act(state, obs):
        return agent.act(state, obs[None], key, 1.0, False)[0]

    example = np.zeros(agent.repr.obs_dim, np.float32)
    with jax.default_device(device):
        executable, compile_s = compile_aot(jax.jit(act), state, example)
    return lambda obs: jax.device_get(executable(state, obs)), compile_s


def onnx_policy(agent: Agent, state: AgentState, env) -> tuple[Callable, float] | None:
    """(obs (obs_dim,) -> action, seconds to build the model and session), or None without
    onnxruntime: the exported ONNX model in a CPU ``InferenceSession`` with one intra-op
    thread (one observation gains nothing from more)."""
    try:
        import onnxruntime as ort
    except ImportError:
        return None
    start = time.perf_counter()
    model = onnx_model(policy_graph(agent, state, env)).SerializeToString()
    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    session = ort.InferenceSession(model, options, providers=["CPUExecutionProvider"])
    setup_s = time.perf_counter() - start
    return lambda obs: session.run(None, {"obs": obs[None]})[0][0], setup_s


def latency(policy: Callable, observations: np.ndarray, warmup: int) -> dict:
    """Per-call wall times of ``policy(obs)`` over ``observations`` (N, obs_dim), after
    ``warmup`` untimed calls: median, p99 and max in microseconds."""
    for obs in observations[:warmup]:
        policy(obs)
    times = np.empty(len(observations))
    for i, obs in enumerate(observations):
        start = time.perf_counter()
        policy(obs)
        times[i] = time.perf_counter() - start
    times *= 1e6
    return {
        "calls": len(observations),
        "median_us": float(np.median(times)),
        "p99_us": float(np.percentile(times, 99)),
        "max_us": float(times.max()),
        "mean_us": float(times.mean()),
    }


def measure(algo: str, rep: str, calls: int, quick: bool, iterations: int) -> list[dict]:
    """The JAX, NumPy and ONNX Runtime rows of one method (its training benchmark
    config, 1 seed)."""
    config = bench_config(algo, rep, 1, iterations, quick)
    trainer = trainer_for(config)
    agent = trainer.agent
    cpu = jax.devices("cpu")[0]
    with jax.default_device(cpu):
        state = random_agent_state(agent)
    observations = np.random.default_rng(0).uniform(-1, 1, (calls, agent.repr.obs_dim))
    observations = observations.astype(np.float32)
    jitted, compile_s = jax_policy(agent, state, cpu)
    base = {"method": config.method, "algo": algo, "repr": rep, "hidden": list(config.agent.hidden)}
    warmup = min(100, calls)
    rows = [
        {"path": "jax (cpu)", "compile_s": compile_s, **latency(jitted, observations, warmup)},
        {
            "path": "numpy",
            "compile_s": 0.0,
            **latency(numpy_policy(agent, state), observations, warmup),
        },
    ]
    onnx = onnx_policy(agent, state, trainer.env)
    if onnx is not None:
        session, setup_s = onnx
        rows.append(
            {"path": "onnxruntime", "compile_s": setup_s, **latency(session, observations, warmup)}
        )
    return [{**base, **row} for row in rows]


def table(payload: dict) -> str:
    """The markdown table of a payload, with its notes."""
    return results_table(payload, COLUMNS)


def run(
    methods,
    calls: int,
    quick: bool,
    budget: Budget | None = None,
    iterations: int | None = None,
) -> dict:
    """Every path for every method within the budget; returns the JSON payload."""
    budget = budget or Budget()
    iterations = iterations or DEFAULT_ITERATIONS[quick]
    info = machine_info()
    print(f"# policy latency on the CPU ({info['cpu']}), jax {info['jax']}")
    rows, last_s = [], 0.0
    for algo, rep in methods:
        if budget.allows(f"latency {algo}:{rep}", last_s):
            start = time.perf_counter()
            rows += measure(algo, rep, calls, quick, iterations)
            last_s = time.perf_counter() - start
    notes = budget.skipped + [
        f"one observation -> one action, control period {CONTROL_PERIOD_MS:g} ms; "
        "jax path includes the host-to-device copy of the observation and jax.device_get",
        "random parameters (latency depends on the shapes only); CPU shared with other "
        "processes inflates p99",
        "onnxruntime: compile s is building the model and the session; the row is absent "
        "without onnxruntime (pip install 'jaxogn[export]')",
    ]
    payload = {
        "benchmark": "policy_latency",
        "machine": info,
        "config": {
            "methods": [list(m) for m in methods],
            "calls": calls,
            "quick": quick,
            "openblas_coretype": os.environ.get("OPENBLAS_CORETYPE"),
        },
        "results": rows,
        "notes": notes,
    }
    print(table(payload))
    return payload


def main(argv=None) -> dict:
    parser = base_parser(__doc__.splitlines()[0])
    parser.add_argument("--methods", default="td3:amelpred-sto,sac:none,dqn:none")
    parser.add_argument("--calls", type=int, default=5_000, help="timed calls per path")
    args = parser.parse_args(argv)
    if args.quick:
        args.calls = 300
    try:
        methods = parse_methods(args.methods)
    except ValueError as e:
        parser.error(str(e))
    if args.calls < 1:
        parser.error("--calls must be >= 1")
    payload = run(methods, args.calls, args.quick)
    write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(sys.argv[1:])
