"""The benchmark suite: every benchmark in one run, one JSON file each under ``--out``,
plus ``suite.json`` (what ran, how long, what failed) and ``summary.md`` (every table).

    python -m benchmarks [--quick] [--only env,train,eval,latency,peers] --out DIR
    python -m benchmarks --device-suite [--quick] [--budget-s 400] --out DIR
    jaxogn bench ...                                  (the same arguments)

Plain mode runs each benchmark at its defaults (``--quick``: tiny sizes that finish in
minutes on a 2-core CPU; CI runs it), the paper protocol only with ``--paper-protocol``.
``--device-suite`` runs the most informative sizes of every benchmark for one GPU
within ``--budget-s`` (default 400 s): each stage gets a share of the time left and
skips, and records, the points predicted to overrun it; the protocol runs at as many
steps as its share allows and is extrapolated to 450 000. Files: at most 7, flat in
``--out``: env.json, train.json (protocol included), eval.json, latency.json,
peers.json, suite.json, summary.md.
"""

from __future__ import annotations

import argparse
import faulthandler
import math
import sys
import time
import traceback
from pathlib import Path

import jax

from benchmarks import env_throughput, eval_throughput, peers, policy_latency, train_throughput
from benchmarks.common import Budget, machine_info, str_list, write_json

STAGES = ("env", "train", "eval", "latency", "peers", "protocol")
#: Output file of each stage (the protocol's rows join the training benchmark's).
FILES = {
    "env": "env.json",
    "train": "train.json",
    "eval": "eval.json",
    "latency": "latency.json",
    "peers": "peers.json",
    "protocol": "train.json",
}
#: Device suite: each stage's share of the time left when it starts (among those left).
SHARES = {"env": 14, "train": 34, "eval": 7, "latency": 4, "peers": 23, "protocol": 18}
DEVICE_BUDGET_S = 400.0
#: With a budget, the run dumps its stacks and exits this long past it (a hang).
WATCHDOG_GRACE_S = 180.0
#: The fewest protocol steps the device suite runs (50 chunks of 50 steps).
MIN_PROTOCOL_STEPS = 2_500

#: Device-suite training points, most informative first: the AmelPred cost pair, the
#: SB3 comparison's vanilla rows, the seed scaling, then the rest of the grid.
DEVICE_TRAIN_POINTS = (
    [("td3", "amelpred-sto", 5), ("td3", "none", 5), ("sac", "none", 5)]
    + [("td3", "none", 1), ("sac", "none", 1)]
    + [("td3", "amelpred-sto", s) for s in (1, 16, 64, 256)]
    + [("dqn", "none", 5), ("sac", "amelpred-sto", 5), ("dqn", "amelpred-sto", 5)]
    + [(a, "amelpred-det", 5) for a in ("td3", "sac", "dqn")]
    + [(a, r, 5) for r in ("spr", "ni") for a in ("td3", "sac")]
)
QUICK_TRAIN_POINTS = [("td3", "none", 1), ("td3", "amelpred-sto", 1)]
LATENCY_METHODS = [("td3", "amelpred-sto"), ("sac", "none"), ("dqn", "none")]
PROTOCOL_METHODS = [("td3", "amelpred-sto"), ("td3", "none")]


def plan(quick: bool, device: bool, protocol_steps: int | None) -> dict[str, dict]:
    """Settings of every stage for the mode (see the module docstring); protocol steps
    None: 400 when quick, fitted to the time left in the device suite, else 450 000."""
    iterations = train_throughput.DEFAULT_ITERATIONS[quick] if not device or quick else 200
    if quick:
        return {
            "env": {"sizes": {"analytic": [1, 64]}, "steps": 5, "repeats": 2},
            "train": {"points": QUICK_TRAIN_POINTS, "iterations": iterations, "repeats": 2},
            "eval": {"methods": [("td3", "amelpred-sto")], "seeds": [1], "repeats": 2},
            "latency": {"methods": LATENCY_METHODS, "calls": 300},
            "peers": {
                "algos": ["td3"],
                "seeds": [1],
                "repeats": 2,
                "sb3_steps": 24,
                "sb3_repeats": 2,
                "cf_sizes": [1, 64],
                "cf_steps": 100,
            },
            "protocol": {
                "methods": [("td3", "amelpred-sto")],
                "seeds": 1,
                "steps": protocol_steps or 400,
            },
            "iterations": iterations,
        }
    sizes = [1, 1024, 16 * 1024, 256 * 1024, 1024 * 1024]
    if device:
        points = DEVICE_TRAIN_POINTS
        env_sizes = {"analytic": sizes, "mjx": [1024, 16 * 1024]}
        peer = {"algos": ["td3", "sac"], "seeds": [1, 5], "sb3_steps": 200, "sb3_repeats": 2}
        peer.update(sb3_parallel=[5], cf_sizes=sizes, cf_steps=100)
    else:
        points = [(a, r, s) for a, r in train_throughput.ALL_METHODS for s in (1, 5, 16, 64, 256)]
        env_sizes = {"analytic": sizes, "mjx": sizes}
        peer = {"algos": ["td3", "sac"], "seeds": [1, 5, 64], "cf_sizes": [1, 1024, 16 * 1024]}
    return {
        "env": {"sizes": env_sizes, "steps": 50, "repeats": 3},
        "train": {"points": points, "iterations": iterations, "repeats": 3},
        "eval": {"methods": PROTOCOL_METHODS, "seeds": [1, 5], "repeats": 3},
        "latency": {"methods": LATENCY_METHODS, "calls": 2_000 if device else 5_000},
        "peers": {"repeats": 3, **peer},
        "protocol": {
            "methods": PROTOCOL_METHODS,
            "seeds": 5,
            "steps": protocol_steps or (None if device else train_throughput.PAPER_STEPS),
        },
        "iterations": iterations,
    }


# ------------------------------------------------------------------------- stages


def _env(s: dict, budget: Budget, done: dict, quick: bool, iterations: int) -> dict:
    """The env benchmark per backend (its own sizes); MJX only while over 40 % of the
    stage's time is left after the analytic backend."""
    payload, start = None, budget.left()
    for backend, sizes in s["sizes"].items():
        if payload is not None and budget.left() < 0.4 * start:
            budget.skipped.append(f"env {backend}: skipped, too little of the stage's time left")
            continue
        part = env_throughput.run([backend], sizes, s["steps"], s["repeats"], 30.0, None, budget)
        if payload is None:
            payload = part
        else:
            payload["results"] += part["results"]
            payload["notes"] = list(dict.fromkeys(payload["notes"] + part["notes"]))
            payload["config"]["backend"] += [backend]
    payload["config"]["sizes"] = {b: list(v) for b, v in s["sizes"].items()}
    return payload


def _train(s: dict, budget: Budget, done: dict, quick: bool, iterations: int) -> dict:
    return train_throughput.run(s["points"], s["iterations"], s["repeats"], quick, budget=budget)


def _eval(s: dict, budget: Budget, done: dict, quick: bool, iterations: int) -> dict:
    return eval_throughput.run(
        s["methods"], s["seeds"], s["repeats"], quick, budget=budget, iterations=iterations
    )


def _latency(s: dict, budget: Budget, done: dict, quick: bool, iterations: int) -> dict:
    return policy_latency.run(s["methods"], s["calls"], quick, budget=budget, iterations=iterations)


def _peers(s: dict, budget: Budget, done: dict, quick: bool, iterations: int) -> dict:
    return peers.run(
        quick=quick,
        iterations=iterations,
        train_rows=done.get("train", {}).get("results", []),
        env_rows=done.get("env", {}).get("results", []),
        budget=budget,
        **s,
    )


def fit_protocol_steps(
    train_rows, eval_rows, methods, seeds: int, seconds: float
) -> tuple[int, float] | None:
    """Protocol steps per seed that fit ``seconds`` for all ``methods`` (a multiple of
    50 in [2 500, 450 000]) and the predicted seconds of one method at those steps, from
    the first method's training row (nearest seed count: per-step chunk time, compile,
    init) and evaluation row (compile, 5 evaluations); seeds scale linearly. None when
    there is no training row to go by."""
    algo, rep = methods[0]
    rows = [r for r in train_rows if (r["algo"], r["repr"]) == (algo, rep)]
    if not rows:
        return None
    row = min(rows, key=lambda r: abs(r["seeds"] - seeds))
    per_step = row["median_s"] / row["iterations"] * max(seeds / row["seeds"], 1.0)
    evals = [r for r in eval_rows if (r["algo"], r["repr"]) == (algo, rep)]
    evals_s = 0.0
    if evals:
        e = min(evals, key=lambda r: abs(r["seeds"] - seeds))
        evals_s = e["compile_s"] + 5 * e["median_s"] * max(seeds / e["seeds"], 1.0)
    fixed = row["compile_s"] + row["init_s"] + evals_s
    chunks = train_throughput.PAPER_CHUNKS
    steps = int((seconds / len(methods) - fixed) / per_step) // chunks * chunks
    steps = min(max(steps, MIN_PROTOCOL_STEPS), train_throughput.PAPER_STEPS)
    return steps, fixed + steps * per_step


def _protocol(s: dict, budget: Budget, done: dict, quick: bool, iterations: int) -> dict:
    """The protocol rows, merged into the training benchmark's payload; with steps None,
    as many steps as fit the stage's time (none when even the fewest do not)."""
    steps, methods = s["steps"], s["methods"]
    if steps is None:
        train_rows = done.get("train", {}).get("results", [])
        eval_rows = done.get("eval", {}).get("results", [])
        fit = fit_protocol_steps(train_rows, eval_rows, methods, s["seeds"], budget.left())
        steps = 45_000 if fit is None else fit[0]
        if fit is not None and not budget.allows(f"protocol at {steps:,} steps", fit[1]):
            methods = []
    part = train_throughput.run(
        [], iterations, 1, quick, methods, s["seeds"], steps, protocol_budget=budget
    )
    train = done.get("train")
    if train is None:
        return part
    train["protocol"] = part["protocol"]
    train["notes"] += part["notes"]
    for key in ("protocol_methods", "protocol_seeds", "protocol_steps"):
        train["config"][key] = part["config"][key]
    return train


RUNNERS = {
    "env": _env,
    "train": _train,
    "eval": _eval,
    "latency": _latency,
    "peers": _peers,
    "protocol": _protocol,
}
TABLES = {
    "env": env_throughput.table,
    "train": train_throughput.table,
    "eval": eval_throughput.table,
    "latency": policy_latency.table,
    "peers": peers.table,
}
TITLES = {
    "env": "Environment throughput",
    "train": "Training throughput (and the paper protocol)",
    "eval": "Evaluation throughput (24 targets x trials per seed)",
    "latency": "Policy latency on the CPU",
    "peers": "Peers: SB3 and crazyflow",
}


# ---------------------------------------------------------------------------- main


def summary(info: dict, mode: str, done: dict, log: list[dict]) -> str:
    """``summary.md``: the machine, every stage's tables, the stage log."""
    lines = [
        f"# jaxogn benchmarks ({mode})",
        "",
        f"{info['device']} ({info['platform']}, {info['device_count']} device(s)), "
        f"CPU {info['cpu']} x {info['cpu_count']}, jax {info['jax']}, "
        f"commit {info['commit']}, {info['date_utc']}",
    ]
    for name, title in TITLES.items():
        if name in done:
            lines += ["", f"## {title}", "", TABLES[name](done[name])]
    lines += [
        "",
        "## Stages",
        "",
        "| stage | budget s | wall s | status |",
        "|---:|---:|---:|---:|",
    ]
    for e in log:
        budget = "-" if e["budget_s"] is None else f"{e['budget_s']:.0f}"
        lines.append(f"| {e['stage']} | {budget} | {e['wall_s']:.1f} | {e['status']} |")
    return "\n".join(lines) + "\n"


def build_parser(prog: str = "python -m benchmarks") -> argparse.ArgumentParser:
    """The suite's parser; ``prog`` names the command (``jaxogn bench`` there)."""
    parser = argparse.ArgumentParser(
        prog=prog,
        description="The benchmark suite: env, training, evaluation, latency, peers and the "
        "paper protocol, as JSON files, suite.json and summary.md under --out.",
    )
    parser.add_argument(
        "--out", default="bench-results", help="output folder, flat (default %(default)s)"
    )
    parser.add_argument("--quick", action="store_true", help="tiny sizes (CPU, CI)")
    parser.add_argument("--device-suite", action="store_true", help="budgeted one-GPU suite")
    parser.add_argument(
        "--only",
        type=str_list,
        default=None,
        help=f"comma-separated stages of {', '.join(STAGES)} (default: all)",
    )
    parser.add_argument(
        "--budget-s",
        type=float,
        default=None,
        help=f"time budget of the run, s (default: none; {DEVICE_BUDGET_S:.0f} with "
        "--device-suite)",
    )
    parser.add_argument("--paper-protocol", action="store_true", help="plain mode: add it")
    parser.add_argument(
        "--protocol-steps",
        type=int,
        default=None,
        help="protocol steps per seed (default: 400 with --quick, fitted to the budget "
        "with --device-suite, else 450 000)",
    )
    parser.add_argument(
        "--jax-cache",
        default=None,
        help="persistent XLA compilation cache folder: a second run on the same machine "
        "skips compiling (its compile times are then cache loads; default: none)",
    )
    return parser


def parse_args(argv, prog: str = "python -m benchmarks") -> argparse.Namespace:
    parser = build_parser(prog)
    args = parser.parse_args(argv)
    if args.only is not None:
        unknown = sorted(set(args.only) - set(STAGES))
        if unknown:
            parser.error(f"unknown stage(s) {unknown}; choose from {', '.join(STAGES)}")
    if args.budget_s is not None and args.budget_s < 0:
        parser.error("--budget-s must be >= 0")
    if args.protocol_steps is not None:
        try:
            train_throughput.protocol_config("td3", "none", 1, args.protocol_steps, True)
        except ValueError as e:
            parser.error(str(e))
    return args


def run_stages(stages, settings: dict, total: Budget, out: Path, mode: str, quick: bool) -> bool:
    """Run ``stages`` in order, each within its share of ``total``; write every file
    after each stage. Returns whether a stage failed."""
    info = machine_info()
    done, log, failed = {}, [], False
    for i, name in enumerate(stages):
        remaining = sum(SHARES[s] for s in stages[i:])
        seconds = total.left() * SHARES[name] / remaining
        budget = total.share(seconds)
        seconds = None if math.isinf(seconds) else max(seconds, 0.0)
        shown = "unlimited" if seconds is None else f"{seconds:.0f} s"
        print(f"\n=== {name} (budget {shown}) ===", flush=True)
        start = time.perf_counter()
        try:
            payload = RUNNERS[name](settings[name], budget, done, quick, settings["iterations"])
            status = "ok"
        except Exception as err:  # record, go on with the other stages
            traceback.print_exc()
            payload, status, failed = None, f"error: {type(err).__name__}: {err}", True
        wall = time.perf_counter() - start
        log.append({"stage": name, "budget_s": seconds, "wall_s": wall, "status": status})
        if payload is not None:
            done["train" if name == "protocol" else name] = payload
            write_json(out / FILES[name], payload)
        write_json(out / "suite.json", {"machine": info, "mode": mode, "stages": log})
        (out / "summary.md").write_text(summary(info, mode, done, log))
    print((out / "summary.md").read_text())
    return failed


def main(argv=None, prog: str = "python -m benchmarks") -> int:
    """Run the suite; 0 when every stage completed, 1 when one failed (the others
    still ran and every file was written). ``prog`` names the command in messages."""
    args = parse_args(sys.argv[1:] if argv is None else argv, prog)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    device = args.device_suite
    budget_s = args.budget_s if args.budget_s is not None else (DEVICE_BUDGET_S if device else None)
    if args.jax_cache is not None:
        jax.config.update("jax_compilation_cache_dir", args.jax_cache)
    settings = plan(args.quick, device, args.protocol_steps)
    if args.only is not None:
        stages = [s for s in STAGES if s in args.only]
    else:
        stages = [s for s in STAGES if s != "protocol" or device or args.paper_protocol]
    mode = ("device suite" if device else "plain") + (", quick" if args.quick else "")
    mode += "" if budget_s is None else f", budget {budget_s:g} s"
    if budget_s is not None:  # a hang dumps every thread's stack and exits
        faulthandler.dump_traceback_later(budget_s + WATCHDOG_GRACE_S, exit=True)
    try:
        failed = run_stages(stages, settings, Budget.of(budget_s), out, mode, args.quick)
    finally:
        faulthandler.cancel_dump_traceback_later()
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
