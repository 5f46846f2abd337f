"""Training throughput: env steps/s and gradient updates/s of the compiled train loop,
per algorithm, representation and number of vmapped seeds; and the wall time of the
paper protocol (``--paper-protocol``).

One point: ``make_train`` for ``num_seeds`` seeds (one env each), ``learning_starts`` =
one chunk of ``--iterations`` env iterations. The first chunk (random actions, it fills
the buffer) is the warm-up call; the ``--repeats`` timed chunks after it update at
every train-frequency step (TD3/SAC: every iteration; DQN: every 4th). Compile time
(``trainer.chunk.lower(state).compile()``) and the first ``init`` (its compile
included) are reported apart. Env steps/s and updates/s count every seed.

The paper protocol (init, 50 chunks, 5 evaluations of 24 targets x 10 trials, as
``jaxogn.experiment.runner`` runs it minus checkpoints and files) for TD3-AmelPredSto and TD3 x 5
seeds; with ``--protocol-steps N`` < 450 000 it runs 50 chunks of N / 50 steps and
extrapolates the chunk time linearly to 450 000 steps (marked ``extrapolated``).

    python -m benchmarks.train_throughput --methods td3:amelpred-sto,td3:none \\
        --seeds 1,5 --iterations 200 --out train.json
    python -m benchmarks.train_throughput --methods "" --paper-protocol \\
        --protocol-steps 45000
"""

from __future__ import annotations

import json
import statistics
import sys
import time

import jax

from benchmarks.common import (
    Budget,
    base_parser,
    compile_aot,
    int_list,
    machine_info,
    markdown_table,
    str_list,
    time_threaded,
    with_notes,
    write_json,
)
from jaxogn.config import ALGOS, CONTINUOUS_ONLY_REPRS, REPRS, ConfigError, TrainConfig, make_config
from jaxogn.training.trainer import Trainer, make_train

#: Every valid (algorithm, representation) pair.
ALL_METHODS = tuple(
    (a, r) for a in ALGOS for r in REPRS if not (a == "dqn" and r in CONTINUOUS_ONLY_REPRS)
)
PAPER_STEPS = 450_000
PAPER_CHUNKS = 50
PAPER_EVAL_CHUNKS = (5, 10, 20, 35, 50)
PAPER_LEARNING_STARTS = 2_048
#: Env iterations per timed chunk (quick, full).
DEFAULT_ITERATIONS = {True: 8, False: 500}

COLUMNS = (
    ("method", "method", "s"),
    ("seeds", "seeds", "d"),
    ("iterations", "iters", "d"),
    ("compile_s", "compile s", ".1f"),
    ("median_s", "chunk s", ".3f"),
    ("env_steps_per_s", "env steps/s", ",.0f"),
    ("per_seed_steps_per_s", "per seed", ",.0f"),
    ("updates_per_s", "updates/s", ",.0f"),
)
COST_COLUMNS = (
    ("algo", "algo", "s"),
    ("repr", "representation", "s"),
    ("seeds", "seeds", "d"),
    ("vanilla_updates_per_s", "vanilla updates/s", ",.0f"),
    ("repr_updates_per_s", "with repr updates/s", ",.0f"),
    ("cost", "cost (vanilla / repr)", ".2f"),
)
PROTOCOL_COLUMNS = (
    ("method", "method", "s"),
    ("seeds", "seeds", "d"),
    ("steps", "steps run", ","),
    ("compile_s", "compile s", ".1f"),
    ("chunks_s", "chunks s", ".1f"),
    ("evals_s", "evals s", ".1f"),
    ("wall_s", "wall s", ".1f"),
    ("protocol_s", "450K protocol s", ".1f"),
    ("basis", "basis", "s"),
)


def parse_methods(text: str) -> list[tuple[str, str]]:
    """ "td3:amelpred-sto,sac:none" -> pairs; "all" -> every valid pair; "" -> none."""
    if text.strip() == "all":
        return list(ALL_METHODS)
    methods = []
    for part in str_list(text):
        algo, _, rep = part.partition(":")
        if (algo, rep or "none") not in ALL_METHODS:
            raise ValueError(
                f"unknown or invalid method {part!r}; use algo:repr with algo in "
                f"{', '.join(ALGOS)} and repr in {', '.join(REPRS)} (dqn takes no spr/ni)"
            )
        methods.append((algo, rep or "none"))
    return methods


def bench_config(algo: str, rep: str, seeds: int, iterations: int, quick: bool) -> TrainConfig:
    """The config of one benchmark point: the paper's networks and buffer (quick: the
    'smoke' preset's tiny ones), one env per seed, chunks of ``iterations`` steps and
    learning from the second chunk on. Evaluation uses 10 trials (quick: 1)."""
    preset = "smoke" if quick else "paper"
    run = {} if quick else {"buffer_capacity": 65_536}
    return make_config(
        algo,
        rep,
        preset,
        num_seeds=seeds,
        num_envs=1,
        chunk_steps=iterations,
        total_steps=iterations * PAPER_CHUNKS,
        learning_starts=iterations,
        eval_chunks=(PAPER_CHUNKS,),
        eval_trials=1 if quick else 10,
        **run,
    )


_TRAINERS: dict[str, Trainer] = {}
_COMPILED: dict[tuple[str, str], tuple[object, float]] = {}


def _key(config: TrainConfig) -> str:
    return json.dumps(config.to_dict(), sort_keys=True)


def trainer_for(config: TrainConfig) -> Trainer:
    """One trainer per distinct config in this process, so jitted functions are reused
    (the eval, latency and peer benchmarks share the training benchmark's)."""
    key = _key(config)
    if key not in _TRAINERS:
        _TRAINERS[key] = make_train(config)
    return _TRAINERS[key]


def compiled(trainer: Trainer, name: str, state) -> tuple[object, float, bool]:
    """AOT-compiled ``trainer.<name>`` ('chunk' or 'evaluate') for ``state``.

    Returns (executable, compile seconds when it was compiled, whether it was cached).
    """
    key = (_key(trainer.config), name)
    cached = key in _COMPILED
    if not cached:
        _COMPILED[key] = compile_aot(getattr(trainer, name), state)
    return *_COMPILED[key], cached


def timed_init(trainer: Trainer):
    """(state, seconds) of ``trainer.init()`` (the first call includes its compile)."""
    start = time.perf_counter()
    state = jax.block_until_ready(trainer.init())
    return state, time.perf_counter() - start


def measure(algo: str, rep: str, seeds: int, iterations: int, repeats: int, quick: bool) -> dict:
    """One training-throughput point (see the module docstring)."""
    config = bench_config(algo, rep, seeds, iterations, quick)
    trainer = trainer_for(config)
    state, init_s = timed_init(trainer)
    chunk, compile_s, cached = compiled(trainer, "chunk", state)
    start = time.perf_counter()
    state, _ = jax.block_until_ready(chunk(state))
    fill_s = time.perf_counter() - start
    timing, state, logs = time_threaded(chunk, state, repeats, warmup=0)
    del state
    updates = statistics.median(int(log["updates"]) for log in logs)
    steps = config.chunk_steps
    return {
        "method": config.method,
        "algo": algo,
        "repr": rep,
        "seeds": seeds,
        "iterations": iterations,
        "hidden": list(config.agent.hidden),
        "batch_size": config.agent.batch_size,
        "buffer_capacity": config.buffer_capacity,
        "preset": config.preset,
        "init_s": init_s,
        "compile_s": compile_s,
        "compile_cached": cached,
        "fill_s": fill_s,
        "median_s": timing.median_s,
        "min_s": timing.min_s,
        "times_s": list(timing.times_s),
        "updates_per_chunk_per_seed": updates,
        "env_steps_per_s": seeds * steps / timing.median_s,
        "per_seed_steps_per_s": steps / timing.median_s,
        "updates_per_s": seeds * updates / timing.median_s,
    }


def _predicted_s(rows: list[dict], algo: str, rep: str, seeds: int, repeats: int) -> float:
    """A cost guess for a point from the measured ones: the latest compile (and init) of
    the same method, else of any, plus (1 + repeats) chunks scaled linearly in seeds from
    the nearest measured seed count of the same method (0 before any measurement)."""
    if not rows:
        return 0.0
    same = [r for r in rows if (r["algo"], r["repr"]) == (algo, rep)] or rows
    ref = min(same, key=lambda r: abs(r["seeds"] - seeds))
    fixed = same[-1]["compile_s"] + same[-1]["init_s"]
    chunk = ref["median_s"] * max(seeds / ref["seeds"], 1.0)
    return fixed + (1 + repeats) * chunk


def run_points(points, iterations: int, repeats: int, quick: bool, budget: Budget) -> list[dict]:
    """Measure ``points`` = [(algo, repr, seeds)] in order, skipping (and recording in
    ``budget.skipped``) those predicted to overrun the budget."""
    rows = []
    for algo, rep, seeds in points:
        name = f"train {algo}:{rep} x {seeds} seeds"
        if not budget.allows(name, _predicted_s(rows, algo, rep, seeds, repeats)):
            continue
        try:
            row = measure(algo, rep, seeds, iterations, repeats, quick)
        except jax.errors.JaxRuntimeError as err:
            if "RESOURCE_EXHAUSTED" not in str(err):
                raise
            budget.skipped.append(f"{name}: out of memory")
            continue
        rows.append(row)
        print(f"  {name}: {row['env_steps_per_s']:,.0f} env steps/s", flush=True)
    return rows


def amelpred_cost(rows: list[dict]) -> list[dict]:
    """updates/s(vanilla) / updates/s(with representation) per algorithm and seed count,
    for every representation measured beside its vanilla agent."""
    vanilla = {(r["algo"], r["seeds"]): r for r in rows if r["repr"] == "none"}
    out = []
    for r in rows:
        base = vanilla.get((r["algo"], r["seeds"]))
        if r["repr"] == "none" or base is None:
            continue
        out.append(
            {
                "algo": r["algo"],
                "repr": r["repr"],
                "seeds": r["seeds"],
                "vanilla_updates_per_s": base["updates_per_s"],
                "repr_updates_per_s": r["updates_per_s"],
                "cost": base["updates_per_s"] / r["updates_per_s"],
                "vanilla_hidden": base["hidden"],
                "repr_hidden": r["hidden"],
            }
        )
    return out


def protocol_config(algo: str, rep: str, seeds: int, steps: int, quick: bool) -> TrainConfig:
    """The paper protocol scaled to ``steps`` per seed: 50 chunks of steps / 50,
    evaluations after chunks 5, 10, 20, 35, 50, learning starts scaled from 2 048 / 450 000
    (10 trials; quick: the smoke preset's nets and 1 trial)."""
    if steps < PAPER_CHUNKS or steps % PAPER_CHUNKS:
        raise ValueError(f"protocol steps must be a positive multiple of 50, got {steps}")
    return make_config(
        algo,
        rep,
        "smoke" if quick else "paper",
        num_seeds=seeds,
        num_envs=1,
        total_steps=steps,
        chunk_steps=steps // PAPER_CHUNKS,
        learning_starts=PAPER_LEARNING_STARTS * steps // PAPER_STEPS,
        buffer_capacity=2_048 if quick else 65_536,
        eval_chunks=PAPER_EVAL_CHUNKS,
        eval_trials=1 if quick else 10,
    )


def paper_protocol(algo: str, rep: str, seeds: int, steps: int, quick: bool) -> dict:
    """Wall time of the protocol as ``jaxogn.experiment.runner`` runs it (no files): init, then
    every chunk with its logs fetched, and at the evaluation chunks the evaluation
    with its results fetched. Compiles (init, chunk, evaluate) are timed apart."""
    config = protocol_config(algo, rep, seeds, steps, quick)
    trainer = make_train(config)
    _, init_first_s = timed_init(trainer)
    state, init_s = timed_init(trainer)
    chunk, chunk_compile_s, _ = compiled(trainer, "chunk", state)
    evaluate, eval_compile_s, _ = compiled(trainer, "evaluate", state)
    chunks_s = evals_s = 0.0
    for index in range(1, config.num_chunks + 1):
        start = time.perf_counter()
        state, logs = chunk(state)
        jax.device_get(logs)
        chunks_s += time.perf_counter() - start
        if index in config.eval_chunks:
            start = time.perf_counter()
            jax.device_get(evaluate(state))
            evals_s += time.perf_counter() - start
    del state
    compile_s = (init_first_s - init_s) + chunk_compile_s + eval_compile_s
    scale = PAPER_STEPS / steps
    protocol_s = init_s + chunks_s * scale + evals_s
    return {
        "method": config.method,
        "algo": algo,
        "repr": rep,
        "seeds": seeds,
        "steps": steps,
        "chunk_steps": config.chunk_steps,
        "eval_trials": config.eval_trials,
        "hidden": list(config.agent.hidden),
        "preset": config.preset,
        "compile_s": compile_s,
        "init_compile_s": init_first_s - init_s,
        "chunk_compile_s": chunk_compile_s,
        "eval_compile_s": eval_compile_s,
        "init_s": init_s,
        "chunks_s": chunks_s,
        "evals_s": evals_s,
        "wall_s": init_s + chunks_s + evals_s,
        "protocol_s": protocol_s,
        "protocol_with_compile_s": protocol_s + compile_s,
        "extrapolated": steps != PAPER_STEPS,
        "basis": "measured" if steps == PAPER_STEPS else f"extrapolated x{scale:g} from chunks",
    }


def run_protocol(methods, seeds: int, steps: int, quick: bool, budget: Budget) -> list[dict]:
    """``paper_protocol`` for each method, within the budget (the cost of the next one
    is predicted from the last: compile + wall)."""
    rows = []
    for algo, rep in methods:
        predicted = rows[-1]["compile_s"] + rows[-1]["wall_s"] if rows else 0.0
        if not budget.allows(f"protocol {algo}:{rep} x {seeds} seeds", predicted):
            continue
        rows.append(paper_protocol(algo, rep, seeds, steps, quick))
        print(f"  protocol {algo}:{rep}: {rows[-1]['protocol_s']:,.1f} s", flush=True)
    return rows


def table(payload: dict) -> str:
    """Markdown tables of a payload of this benchmark, with its notes."""
    tables = [
        markdown_table(payload[key], columns) if payload[key] else ""
        for key, columns in (
            ("results", COLUMNS),
            ("amelpred_cost", COST_COLUMNS),
            ("protocol", PROTOCOL_COLUMNS),
        )
    ]
    return with_notes(tables, payload["notes"])


def run(
    points,
    iterations: int,
    repeats: int,
    quick: bool,
    protocol_methods=(),
    protocol_seeds: int = 5,
    protocol_steps: int = PAPER_STEPS,
    budget: Budget | None = None,
    protocol_budget: Budget | None = None,
) -> dict:
    """Every throughput point, then the protocol runs; returns the JSON payload."""
    budget = budget or Budget()
    protocol_budget = protocol_budget or budget
    info = machine_info()
    print(f"# training throughput on {info['device']}, jax {info['jax']}")
    rows = run_points(points, iterations, repeats, quick, budget)
    protocol = run_protocol(
        protocol_methods, protocol_seeds, protocol_steps, quick, protocol_budget
    )
    notes = budget.skipped + (protocol_budget.skipped if protocol_budget is not budget else [])
    if rows:
        notes.append(
            "one env per seed; timed chunks all update (learning starts after the warm-up "
            "chunk); env steps/s and updates/s count every seed; paper preset: TD3 with a "
            "representation uses [256, 256] nets, vanilla TD3 [400, 300]"
        )
    if any(r["extrapolated"] for r in protocol):
        notes.append(
            "protocol rows marked extrapolated ran 50 chunks of steps/50 and scale the chunk "
            "time linearly to 450 000 steps (init and the 5 evaluations as measured)"
        )
    payload = {
        "benchmark": "train_throughput",
        "machine": info,
        "config": {
            "points": [list(p) for p in points],
            "iterations": iterations,
            "repeats": repeats,
            "quick": quick,
            "protocol_methods": [list(m) for m in protocol_methods],
            "protocol_seeds": protocol_seeds,
            "protocol_steps": protocol_steps,
        },
        "results": rows,
        "amelpred_cost": amelpred_cost(rows),
        "protocol": protocol,
        "notes": notes,
    }
    print(table(payload))
    return payload


def main(argv=None) -> dict:
    parser = base_parser(__doc__.splitlines()[0])
    parser.add_argument(
        "--methods",
        default="all",
        help='algo:repr list, "all" (every valid pair) or "" (none)',
    )
    parser.add_argument("--seeds", type=int_list, default=int_list("1,5,16,64,256"))
    parser.add_argument("--iterations", type=int, default=None, help="env iterations per chunk")
    parser.add_argument("--paper-protocol", action="store_true", help="also time the protocol")
    parser.add_argument("--protocol-steps", type=int, default=PAPER_STEPS)
    parser.add_argument("--protocol-seeds", type=int, default=5)
    parser.add_argument("--protocol-methods", default="td3:amelpred-sto,td3:none")
    parser.add_argument("--budget-s", type=float, default=None, help="skip what would overrun")
    args = parser.parse_args(argv)
    if args.quick:
        args.seeds, args.repeats = [1], 2
        if args.methods == "all":
            args.methods = "td3:none,td3:amelpred-sto"
        if args.protocol_steps == PAPER_STEPS:
            args.protocol_steps = 400
    try:
        methods = parse_methods(args.methods)
        protocol_methods = parse_methods(args.protocol_methods) if args.paper_protocol else []
        if protocol_methods:
            protocol_config(*protocol_methods[0], args.protocol_seeds, args.protocol_steps, True)
    except (ValueError, ConfigError) as e:
        parser.error(str(e))
    if args.iterations is None:
        args.iterations = DEFAULT_ITERATIONS[args.quick]
    if args.iterations < 1 or args.repeats < 1:
        parser.error("--iterations and --repeats must be >= 1")
    points = [(a, r, s) for a, r in methods for s in args.seeds]
    payload = run(
        points,
        args.iterations,
        args.repeats,
        args.quick,
        protocol_methods,
        args.protocol_seeds,
        args.protocol_steps,
        Budget.of(args.budget_s),
    )
    write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(sys.argv[1:])
