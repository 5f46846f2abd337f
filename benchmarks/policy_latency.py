"""Policy latency for deployment: one observation to one action on the CPU, median and
p99 over many calls, for the jitted encoder + actor and for a NumPy-only export.

JAX path: the agent's deterministic ``act`` (online encoder, then actor; DQN: greedy
Q) for one observation, AOT-compiled for the CPU device (``jax.devices("cpu")``, also on
a GPU machine), called on a host NumPy observation, ended by ``jax.device_get`` of the
action. NumPy path: the Dense / LayerNorm weights exported to NumPy arrays and the same
forward pass written in NumPy (``numpy_policy``; no JAX on the call path). Parameters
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

CONTROL_PERIOD_MS = 160.0
LAYER_NORM_EPS = 1e-5
LEAKY_SLOPE = 0.01

COLUMNS = (
    ("method", "method", "s"),
    ("path", "path", "s"),
    ("compile_s", "compile s", ".2f"),
    ("median_us", "median us", ",.1f"),
    ("p99_us", "p99 us", ",.1f"),
    ("max_us", "max us", ",.0f"),
    ("calls", "calls", ","),
)


# --------------------------------------------------------------------- NumPy export


def _dense(p: dict, x: np.ndarray) -> np.ndarray:
    return x @ p["kernel"] + p["bias"]


def _mlp(p: dict, x: np.ndarray, activation: Callable) -> np.ndarray:
    """``jaxogn.nn.MLP``: Dense_0 .. Dense_{n-2} with ``activation``, then Dense_{n-1}."""
    n = len(p)
    for i in range(n - 1):
        x = activation(_dense(p[f"Dense_{i}"], x))
    return _dense(p[f"Dense_{n - 1}"], x)


def _layer_norm(p: dict, x: np.ndarray) -> np.ndarray:
    mean = x.mean(-1, keepdims=True)
    var = np.square(x - mean).mean(-1, keepdims=True)
    return (x - mean) / np.sqrt(var + LAYER_NORM_EPS) * p["scale"] + p["bias"]


def _relu(x):
    return np.maximum(x, 0.0)


def _leaky_relu(x):
    return np.maximum(x, LEAKY_SLOPE * x)


def _elu(x):
    return np.where(x > 0, x, np.expm1(np.minimum(x, 0.0)))


def _trunk(p: dict, x: np.ndarray) -> np.ndarray:
    return _leaky_relu(_dense(p["Dense_1"], _leaky_relu(_dense(p["Dense_0"], x))))


def _encoder(kind: str, p: dict, latent: int) -> Callable[[np.ndarray], np.ndarray]:
    """The deterministic acting encoder of ``jaxogn.amelpred`` for ``kind``, in NumPy."""
    if kind == "none":
        return lambda obs: obs
    if kind in ("amelpred-det", "spr"):
        return lambda obs: np.tanh(
            _layer_norm(p["LayerNorm_0"], _dense(p["Dense_0"], _trunk(p["Trunk_0"], obs)))
        )
    if kind == "amelpred-sto":
        head = p["GaussianHead_0"]
        return lambda obs: np.tanh(
            _layer_norm(
                head["mu_norm"], _dense(head["Dense_0"], _trunk(p["Trunk_0"], obs))[..., :latent]
            )
        )
    if kind == "ni":
        return lambda obs: _mlp(p, obs, _elu)
    raise ValueError(f"no NumPy export for representation {kind!r}")


def numpy_policy(agent: Agent, state: AgentState) -> Callable[[np.ndarray], np.ndarray]:
    """The deterministic policy as a NumPy function from ``state``'s weights: obs
    (..., obs_dim) float32 -> actions (..., 4) float32 in [-1, 1] (DQN: (...,) indices)."""
    params = jax.tree.map(lambda x: np.asarray(x, np.float32), jax.device_get(state.params))
    encode = _encoder(
        agent.repr_config.kind, params["repr"].get("encoder", {}), agent.repr.latent_dim
    )
    algo = agent.config.algo
    if algo == "dqn":
        q = params["critic"]["params"]["MLP_0"]
        return lambda obs: np.argmax(_mlp(q, encode(obs), _relu), axis=-1)
    actor = params["actor"]["params"]["MLP_0"]
    if algo == "td3":
        return lambda obs: np.tanh(_mlp(actor, encode(obs), _relu))
    dim = agent.algo.action_dim
    return lambda obs: np.tanh(_mlp(actor, encode(obs), _relu)[..., :dim])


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
    """The JAX and NumPy rows of one method (its training benchmark config, 1 seed)."""
    config = bench_config(algo, rep, 1, iterations, quick)
    agent = trainer_for(config).agent
    cpu = jax.devices("cpu")[0]
    with jax.default_device(cpu):
        state = random_agent_state(agent)
    observations = np.random.default_rng(0).uniform(-1, 1, (calls, agent.repr.obs_dim))
    observations = observations.astype(np.float32)
    jitted, compile_s = jax_policy(agent, state, cpu)
    exported = numpy_policy(agent, state)
    base = {"method": config.method, "algo": algo, "repr": rep, "hidden": list(config.agent.hidden)}
    warmup = min(100, calls)
    return [
        {
            **base,
            "path": "jax (cpu)",
            "compile_s": compile_s,
            **latency(jitted, observations, warmup),
        },
        {**base, "path": "numpy", "compile_s": 0.0, **latency(exported, observations, warmup)},
    ]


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
    """Both paths for every method within the budget; returns the JSON payload."""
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
