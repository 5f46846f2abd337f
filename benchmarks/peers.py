"""Peer comparison on one machine in one run: Stable-Baselines3 (the paper's stack)
training TD3 and SAC on the same dynamics through ``jaxogn.envs.gym_env.OGNGymEnv``, against
jaxogn's seed-parallel train loop, as ratios of env steps/s; and, where ``crazyflow``
is installed, its physics steps/s beside our env's at the same world counts.

SB3 runs in child processes (``spawn``), its env's JAX on the CPU (one env per step is
launch-bound, the CPU is its fastest device) and torch on ``--sb3-device`` (SB3's
'auto': CUDA when present), with the same networks, batch, buffer and learning rate as
the jaxogn config, one gradient step per env step after ``learning_starts``. Timed:
``--sb3-repeats`` segments of ``--sb3-steps`` env steps after learning started and a
warm-up segment; the median rate. jaxogn at S seeds trains S independent agents, so
its S-seed rate is compared with (a) one SB3 process, i.e. S SB3 runs one after the
other, and, with ``--sb3-parallel``, (b) S concurrent SB3 processes (torch threads
split between them), where the machine has the cores. An SB3 vector env would train
one agent on S envs (a different algorithm: fewer updates per transition), so it is not
used as the S-seed baseline.

crazyflow runs in a child process (it needs ``SCIPY_ARRAY_API=1`` before scipy loads):
``Sim(control='state')`` (Mellinger position controller at 100 Hz, attitude at 500 Hz,
first-principles dynamics, Euler at 500 Hz = our 2 ms physics step), random position
set-points, ``--cf-steps`` physics steps per timed call. A peer that is not installed
is recorded as such (with the reason), not an error.

    python -m benchmarks.peers --seeds 1,5 --sb3-steps 300 --out peers.json
"""

from __future__ import annotations

import contextlib
import importlib.util
import multiprocessing
import os
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import jax

from benchmarks import env_throughput, train_throughput
from benchmarks.common import (
    Budget,
    base_parser,
    int_list,
    machine_info,
    markdown_table,
    str_list,
    with_notes,
    write_json,
)

SB3_COLUMNS = (
    ("algo", "algo", "s"),
    ("hidden", "nets", "s"),
    ("processes", "SB3 processes", "d"),
    ("device", "torch device", "s"),
    ("steps_per_s", "SB3 env steps/s", ",.1f"),
)
RATIO_COLUMNS = (
    ("algo", "algo", "s"),
    ("seeds", "jaxogn seeds", "d"),
    ("jaxogn_steps_per_s", "jaxogn env steps/s", ",.0f"),
    ("sb3_processes", "SB3 processes", "d"),
    ("sb3_steps_per_s", "SB3 env steps/s", ",.1f"),
    ("ratio", "ratio", ",.1f"),
)
CF_COLUMNS = (
    ("num_envs", "worlds", ","),
    ("crazyflow_physics_steps_per_s", "crazyflow physics steps/s", ",.0f"),
    ("jaxogn_physics_steps_per_s", "jaxogn physics steps/s", ",.0f"),
    ("ratio", "jaxogn / crazyflow", ".2f"),
)
#: crazyflow 0.4.0's metadata pins ``jax!=0.10.2``: ``pip install crazyflow`` replaces
#: jax, so it has to be installed with ``--no-deps`` (plus its pure-Python needs).
CRAZYFLOW_NOTE = (
    "crazyflow 0.4.0 requires jax!=0.10.2 and casadi (a ~93 MB wheel); install it with "
    "pip install --no-deps crazyflow casadi ml-collections einops imageio "
    "array-api-compat array-api-extra"
)


def installed(*modules: str) -> list[str]:
    """The names among ``modules`` that cannot be imported here."""
    return [m for m in modules if importlib.util.find_spec(m) is None]


@contextlib.contextmanager
def _environ(**values: str):
    """Set environment variables for child processes started inside the block."""
    saved = {k: os.environ.get(k) for k in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _in_children(fn, specs: list[dict], env: dict, barrier: bool = False) -> list[dict]:
    """Run ``fn(spec[, barrier])`` for every spec, each in its own spawned process at
    the same time; with ``barrier`` they start their timed part together."""
    ctx = multiprocessing.get_context("spawn")
    with _environ(**env), ctx.Manager() as manager:
        sync = manager.Barrier(len(specs)) if barrier else None
        with ProcessPoolExecutor(len(specs), mp_context=ctx) as pool:
            futures = [pool.submit(fn, spec, sync) for spec in specs]
            return [f.result() for f in futures]


# ----------------------------------------------------------------------------- SB3


def sb3_spec(
    algo: str, quick: bool, iterations: int, steps: int, repeats: int, device: str
) -> dict:
    """SB3 hyper-parameters of the jaxogn benchmark config of ``algo`` (no
    representation) and the timing plan."""
    config = train_throughput.bench_config(algo, "none", 1, iterations, quick)
    a = config.agent
    return {
        "algo": algo,
        "hidden": list(a.hidden),
        "lr": a.lr,
        "batch_size": a.batch_size,
        "buffer_size": config.buffer_capacity,
        "gamma": a.gamma,
        "tau": a.tau,
        "policy_delay": a.policy_delay,
        "exploration_noise": a.exploration_noise,
        "learning_starts": 16 if quick else 100,
        "warmup_steps": 8 if quick else 50,
        "steps": steps,
        "repeats": repeats,
        "device": device,
        "threads": 0,
        "seed": 0,
    }


def _sb3_worker(spec: dict, barrier=None) -> dict:
    """In a child process: build SB3's model on ``OGNGymEnv``, learn past
    ``learning_starts`` and a warm-up, then time ``repeats`` segments of ``steps``."""
    import numpy as np
    import torch
    from stable_baselines3 import SAC, TD3
    from stable_baselines3.common.noise import NormalActionNoise

    from jaxogn.envs.gym_env import OGNGymEnv

    if spec["threads"]:
        torch.set_num_threads(spec["threads"])
    kwargs = dict(
        learning_rate=spec["lr"],
        buffer_size=spec["buffer_size"],
        learning_starts=spec["learning_starts"],
        batch_size=spec["batch_size"],
        tau=spec["tau"],
        gamma=spec["gamma"],
        train_freq=1,
        gradient_steps=1,
        policy_kwargs={"net_arch": spec["hidden"]},
        device=spec["device"],
        seed=spec["seed"],
        verbose=0,
    )
    env = OGNGymEnv()
    if spec["algo"] == "td3":
        noise = NormalActionNoise(np.zeros(4), spec["exploration_noise"] * np.ones(4))
        model = TD3(
            "MlpPolicy", env, action_noise=noise, policy_delay=spec["policy_delay"], **kwargs
        )
    else:
        model = SAC("MlpPolicy", env, **kwargs)
    model.learn(spec["learning_starts"] + spec["warmup_steps"])
    if barrier is not None:
        barrier.wait(timeout=600)
    times = []
    for _ in range(spec["repeats"]):
        start = time.perf_counter()
        model.learn(spec["steps"], reset_num_timesteps=False)
        times.append(time.perf_counter() - start)
    return {
        "steps_per_s": spec["steps"] / statistics.median(times),
        "times_s": times,
        "device": str(model.device),
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
        "sb3": importlib.import_module("stable_baselines3").__version__,
    }


def measure_sb3(spec: dict, processes: int) -> dict:
    """SB3's rate in ``processes`` concurrent runs (seeds 0..P-1), summed."""
    threads = max(1, (os.cpu_count() or 1) // processes) if processes > 1 else 0
    specs = [{**spec, "seed": i, "threads": threads} for i in range(processes)]
    env = {"JAX_PLATFORMS": "cpu", "XLA_PYTHON_CLIENT_PREALLOCATE": "false"}
    start = time.perf_counter()
    results = _in_children(_sb3_worker, specs, env, barrier=processes > 1)
    return {
        "algo": spec["algo"],
        "hidden": "x".join(map(str, spec["hidden"])),
        "processes": processes,
        "device": results[0]["device"],
        "torch": results[0]["torch"],
        "sb3": results[0]["sb3"],
        "torch_threads": results[0]["torch_threads"],
        "steps_per_s": sum(r["steps_per_s"] for r in results),
        "per_process_steps_per_s": [r["steps_per_s"] for r in results],
        "spec": spec,
        "wall_s": time.perf_counter() - start,
    }


# ----------------------------------------------------------------------- crazyflow


def _crazyflow_worker(spec: dict, barrier=None) -> dict:
    """In a child process: crazyflow's physics steps/s at each world count."""
    import crazyflow  # first: it sets SCIPY_ARRAY_API before scipy loads
    import jax.numpy as jnp
    import numpy as np
    from crazyflow import Sim

    rows = []
    for n in spec["sizes"]:
        if rows:
            predicted = rows[-1]["compile_s"] + (spec["repeats"] + 1) * rows[-1]["median_s"] * (
                n / rows[-1]["num_envs"]
            )
            if time.time() + predicted > spec["deadline"]:
                break
        sim = Sim(n_worlds=n, n_drones=1, control="state", device=jax.default_backend())
        goal = np.zeros((n, 1, 16), np.float32)
        goal[..., :2] = np.random.default_rng(0).uniform(-1, 1, (n, 1, 2))
        goal[..., 2], goal[..., 12] = 1.0, 1.0  # z = 1 m, identity quaternion (w last)
        sim.state_control(jnp.asarray(goal))
        step = sim.build_step_fn()
        start = time.perf_counter()
        executable = step.lower(sim.data, n_steps=spec["steps"]).compile()
        compile_s = time.perf_counter() - start
        data = jax.block_until_ready(executable(sim.data))
        times = []
        for _ in range(spec["repeats"]):
            start = time.perf_counter()
            data = jax.block_until_ready(executable(data))
            times.append(time.perf_counter() - start)
        median = statistics.median(times)
        rows.append(
            {
                "num_envs": n,
                "steps": spec["steps"],
                "compile_s": compile_s,
                "median_s": median,
                "times_s": times,
                "crazyflow_physics_steps_per_s": n * spec["steps"] / median,
            }
        )
    return {"version": crazyflow.__version__, "freq_hz": sim.freq, "rows": rows}


def measure_crazyflow(sizes, steps: int, repeats: int, env_rows, budget: Budget) -> dict:
    """crazyflow beside our env (``env_rows``: env benchmark rows on this device, the
    missing sizes measured here) at the same world counts."""
    missing = installed("crazyflow", "casadi")
    if missing:
        return {"installed": False, "reason": f"not importable: {', '.join(missing)}"}
    if not budget.allows("crazyflow", 0.0):
        return {"installed": True, "skipped": True}
    env = {"SCIPY_ARRAY_API": "1", "XLA_PYTHON_CLIENT_PREALLOCATE": "false"}
    spec = {"sizes": list(sizes), "steps": steps, "repeats": repeats}
    spec["deadline"] = time.time() + min(budget.left(), 1e9)
    try:
        result = _in_children(_crazyflow_worker, [spec], env)[0]
    except Exception as err:  # a peer's failure is a result, not a crash of the suite
        return {"installed": True, "error": f"{type(err).__name__}: {err}"}
    skipped = sorted(set(sizes) - {row["num_envs"] for row in result["rows"]})
    if skipped:
        budget.skipped.append(f"crazyflow: stopped before {skipped} worlds (time budget)")
    ours = {r["num_envs"]: r for r in env_rows if r["backend"] == "analytic"}
    for row in result["rows"]:
        n = row["num_envs"]
        if n not in ours:
            last = max(ours.values(), key=lambda r: r["num_envs"], default=None)
            cost = (
                last and last["compile_s"] + (repeats + 1) * last["median_s"] * n / last["num_envs"]
            )
            if not budget.allows(f"jaxogn env x {n:,} envs beside crazyflow", cost or 0.0):
                continue
            ours[n] = env_throughput.measure("analytic", n, 10, repeats, None)
        row["jaxogn_physics_steps_per_s"] = ours[n]["physics_steps_per_s"]
        row["ratio"] = row["jaxogn_physics_steps_per_s"] / row["crazyflow_physics_steps_per_s"]
    return {"installed": True, **result}


# ------------------------------------------------------------------------ the run


def jaxogn_rows(algos, seeds, iterations: int, repeats: int, quick: bool, have, budget: Budget):
    """jaxogn's vanilla rows for ``algos`` x ``seeds``: those in ``have`` (training
    benchmark rows of this run with the same iterations and preset) are reused, the rest
    measured."""
    preset = "smoke" if quick else "paper"
    found = {
        (r["algo"], r["seeds"]): r
        for r in have
        if r["repr"] == "none" and r["iterations"] == iterations and r["preset"] == preset
    }
    todo = [(a, "none", s) for a in algos for s in seeds if (a, s) not in found]
    for row in train_throughput.run_points(todo, iterations, repeats, quick, budget):
        found[(row["algo"], row["seeds"])] = row
    return [found[(a, s)] for a in algos for s in seeds if (a, s) in found]


def ratios(jax_rows: list[dict], sb3_rows: list[dict]) -> list[dict]:
    """jaxogn env steps/s at S seeds / SB3 env steps/s, against one SB3 process (S runs in
    sequence) and against S concurrent processes where measured."""
    out = []
    for j in jax_rows:
        for s in sb3_rows:
            if s["algo"] == j["algo"] and s["processes"] in (1, j["seeds"]):
                out.append(
                    {
                        "algo": j["algo"],
                        "seeds": j["seeds"],
                        "jaxogn_steps_per_s": j["env_steps_per_s"],
                        "sb3_processes": s["processes"],
                        "sb3_steps_per_s": s["steps_per_s"],
                        "ratio": j["env_steps_per_s"] / s["steps_per_s"],
                    }
                )
    return out


def table(payload: dict) -> str:
    """The markdown tables of a payload, with its notes."""
    sb3, ratio_rows, cf = payload["sb3"]["rows"], payload["ratios"], payload["crazyflow"]
    tables = [
        markdown_table(sb3, SB3_COLUMNS) if sb3 else "",
        markdown_table(ratio_rows, RATIO_COLUMNS) if ratio_rows else "",
        markdown_table(cf["rows"], CF_COLUMNS) if cf.get("rows") else "",
    ]
    return with_notes(tables, payload["notes"])


def run(
    algos,
    seeds,
    quick: bool,
    iterations: int | None = None,
    repeats: int = 3,
    sb3_steps: int = 300,
    sb3_repeats: int = 3,
    sb3_device: str = "auto",
    sb3_parallel=(),
    cf_sizes=(1, 1024),
    cf_steps: int = 1000,
    train_rows=(),
    env_rows=(),
    budget: Budget | None = None,
) -> dict:
    """SB3 (1 process, and ``sb3_parallel`` process counts), jaxogn's rows, the ratios
    and crazyflow; returns the JSON payload."""
    budget = budget or Budget()
    iterations = iterations or train_throughput.DEFAULT_ITERATIONS[quick]
    info = machine_info()
    print(f"# peers on {info['device']} ({info['cpu_count']} CPUs), jax {info['jax']}")
    notes = []
    missing = installed("stable_baselines3", "torch")
    sb3 = {"installed": not missing, "rows": []}
    if missing:
        sb3["reason"] = f"not importable: {', '.join(missing)} (pip install '.[peer]')"
        notes.append(f"SB3 not installed ({sb3['reason']}): no SB3 rows or ratios")
    else:
        last_s = 0.0
        for algo in algos:
            spec = sb3_spec(algo, quick, iterations, sb3_steps, sb3_repeats, sb3_device)
            for procs in [1, *sorted(set(sb3_parallel) - {1})]:
                if procs > (os.cpu_count() or 1):
                    notes.append(f"SB3 {algo} x {procs} processes: more than the CPUs, skipped")
                    continue
                if not budget.allows(f"SB3 {algo} x {procs} processes", last_s):
                    continue
                try:
                    row = measure_sb3(spec, procs)
                except Exception as err:  # a peer's failure is a result, not a crash
                    notes.append(
                        f"SB3 {algo} x {procs} processes failed: {type(err).__name__}: {err}"
                    )
                    continue
                last_s = row["wall_s"]
                sb3["rows"].append(row)
                print(f"  SB3 {algo} x {procs}: {row['steps_per_s']:,.1f} steps/s", flush=True)
    jax_rows = jaxogn_rows(algos, seeds, iterations, repeats, quick, train_rows, budget)
    cf = measure_crazyflow(cf_sizes, cf_steps, repeats, list(env_rows), budget)
    if not cf["installed"]:
        notes.append(f"crazyflow not installed ({cf['reason']}); {CRAZYFLOW_NOTE}")
    elif "error" in cf:
        notes.append(f"crazyflow failed: {cf['error']}")
    notes = budget.skipped + notes
    notes.append(
        "ratio = jaxogn env steps/s (all seeds) / SB3 env steps/s; SB3 processes 1 = the S "
        "seeds' SB3 runs one after another; same nets, batch, buffer, lr, 1 update per step"
    )
    payload = {
        "benchmark": "peers",
        "machine": info,
        "config": {
            "algos": list(algos),
            "seeds": list(seeds),
            "iterations": iterations,
            "quick": quick,
            "sb3_steps": sb3_steps,
            "sb3_repeats": sb3_repeats,
            "sb3_device": sb3_device,
            "sb3_parallel": list(sb3_parallel),
            "sb3_env_device": "cpu",
            "cf_sizes": list(cf_sizes),
            "cf_steps": cf_steps,
        },
        "sb3": sb3,
        "jaxogn": jax_rows,
        "ratios": ratios(jax_rows, sb3["rows"]),
        "crazyflow": cf,
        "notes": notes,
    }
    print(table(payload))
    return payload


def main(argv=None) -> dict:
    parser = base_parser(__doc__.splitlines()[0])
    parser.add_argument("--algos", type=str_list, default=["td3", "sac"])
    parser.add_argument("--seeds", type=int_list, default=int_list("1,5,64"))
    parser.add_argument("--iterations", type=int, default=None, help="jaxogn chunk iterations")
    parser.add_argument("--sb3-steps", type=int, default=300)
    parser.add_argument("--sb3-repeats", type=int, default=3)
    parser.add_argument("--sb3-device", default="auto", help="torch device (SB3's 'auto')")
    parser.add_argument(
        "--sb3-parallel", type=int_list, default=[], help="also time this many SB3 processes"
    )
    parser.add_argument("--cf-sizes", type=int_list, default=int_list("1,1K,16K"))
    parser.add_argument("--cf-steps", type=int, default=1000, help="crazyflow steps per call")
    args = parser.parse_args(argv)
    if args.quick:
        args.algos, args.seeds = ["td3"], [1]
        args.sb3_steps, args.sb3_repeats, args.repeats = 24, 2, 2
        args.cf_sizes, args.cf_steps = [1, 64], 100
    bad = sorted(set(args.algos) - {"td3", "sac"})
    if bad:
        parser.error(f"SB3 comparison covers td3 and sac, got {bad}")
    if min(args.sb3_steps, args.sb3_repeats, args.repeats, args.cf_steps) < 1:
        parser.error("step counts and repeats must be >= 1")
    payload = run(
        args.algos,
        args.seeds,
        args.quick,
        args.iterations,
        args.repeats,
        args.sb3_steps,
        args.sb3_repeats,
        args.sb3_device,
        args.sb3_parallel,
        args.cf_sizes,
        args.cf_steps,
    )
    write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(sys.argv[1:])
