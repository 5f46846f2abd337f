"""The host loop around the compiled trainer: chunks, evaluations, checkpoints, logs.

Nothing crosses to the host inside a chunk; between chunks the loop fetches the
chunk's logs (one transfer), writes a ``metrics.jsonl`` line, evaluates at the
protocol's checkpoints, saves orbax checkpoints and advances the progress bar.

The runs are sharded over every visible device (or ``devices`` of them) and, in a
multi-host job (``jaxogn.training.distributed``), over every process's devices; only process 0
writes files. A sweep trains every point in the one program and writes one run
directory per point plus a side-by-side table (see ``jaxogn.experiment.rundir``).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import jax
import numpy as np
from tqdm.auto import tqdm

from jaxogn.config import CHECKPOINT_MINUTES, ConfigError, TrainConfig, validate, with_variants
from jaxogn.experiment import interrupt, memory, midchunk, sweep_summary
from jaxogn.experiment.interrupt import Interrupted
from jaxogn.experiment.progress import CpuEstimate, table_line
from jaxogn.experiment.rundir import (
    SWEEP_FILE,
    Checkpoints,
    RunDir,
    RunDirError,
    SweepDir,
    read_config,
    read_sweep,
)
from jaxogn.training import distributed
from jaxogn.training.trainer import Trainer, TrainState, combine, make_train

#: Per-step arrays stored at reduced precision (trajectories for figures).
_HALF = ("positions", "yaw")


def eval_arrays(trainer: Trainer, results: dict, step: int) -> dict[str, np.ndarray]:
    """Evaluation results (seeds, targets, trials, ...; other envs: seeds, episodes) as
    the npz file's arrays, with the evaluation's extras (OGN: targets and start)."""
    out = {k: np.asarray(v, np.float16 if k in _HALF else None) for k, v in results.items()}
    out.update(trainer.evaluation.arrays(trainer.env), step=np.asarray(step))
    return out


def eval_record(trainer: Trainer, results: dict, chunk: int, step: int) -> dict:
    """The metrics.jsonl line of an evaluation: the evaluation's per-seed summary (OGN:
    SR, SPL, DTS, return; other envs: return, length)."""
    summary = trainer.evaluation.summarise(results, trainer.env)
    record = {"kind": "eval", "chunk": chunk, "step": step}
    record.update({k: np.asarray(v).tolist() for k, v in summary.items()})
    return record


def chunk_record(trainer: Trainer, logs: dict, chunk: int, seconds: float) -> dict:
    """The metrics.jsonl line of a chunk (losses and the env's episode stats per
    seed: return, and for OGN success); ``logs``
    are host arrays (of one sweep point's seeds), ``seconds`` the chunk's wall time
    without compilation. ``steps_per_s`` and ``updates_per_s`` count every real run
    of the compiled program (all sweep points, no padding)."""
    cfg = trainer.config
    updates = float(logs["updates"])
    return {
        "kind": "chunk",
        "chunk": chunk,
        "step": chunk * cfg.chunk_steps,
        "seconds": seconds,
        "steps_per_s": cfg.chunk_steps * trainer.layout.num_runs / seconds,
        "updates_per_s": updates * trainer.layout.num_runs / seconds,
        "losses": {k: np.asarray(v).tolist() for k, v in logs["losses"].items()},
        "episodes": np.asarray(logs["episodes"]).tolist(),
        **{m: np.asarray(logs[m]).tolist() for m in trainer.environment.episode_metrics},
    }


def _point(tree, runs: slice):
    """The runs ``runs`` of host arrays with a leading run axis (scalars kept)."""
    return jax.tree.map(lambda x: x[runs] if np.ndim(x) else x, tree)


def restore_state(trainer: Trainer, checkpoints: Checkpoints, chunk: int, runs=None) -> TrainState:
    """The state saved at ``chunk`` as ``trainer``'s state.

    ``runs``: the saved runs that are ``trainer``'s real runs, in order (default: the
    first ``num_runs``). A checkpoint of the same layout restores straight into the
    trainer's shardings; one of another layout (saved on another device count, so
    with other padding, or a sweep of which ``trainer`` is one point) is restored
    replicated (it must fit on one device), then re-laid out with ``take_runs``.
    """
    runs = tuple(range(trainer.layout.num_runs)) if runs is None else tuple(runs)
    saved = checkpoints.saved_runs(chunk)
    if saved == trainer.layout.padded_runs and runs == tuple(range(trainer.layout.num_runs)):
        return checkpoints.restore(chunk, trainer.abstract_state())
    return trainer.take_runs(checkpoints.restore(chunk, trainer.abstract_state(saved)), runs)


@interrupt.interruptible
def run(
    config: TrainConfig,
    out_dir,
    *,
    resume: bool = False,
    force: bool = False,
    checkpoint_every: int = 1,
    checkpoint_minutes: float = CHECKPOINT_MINUTES,
    progress: bool = True,
    on_record: Callable[[dict], None] | None = None,
    stop_after: int | None = None,
    devices: int | None = None,
    sweep: dict[str, list[float]] | None = None,
    env: tuple | None = None,
) -> tuple[TrainState, list[dict]]:
    """Train ``config`` into ``out_dir`` (see ``jaxogn.experiment.rundir`` for the layout).

    Args:
        resume: continue from the last checkpoint of ``out_dir`` (a chunk's, or a
            later partial one, see ``jaxogn.experiment.midchunk``).
        force: delete an existing run in ``out_dir`` first.
        checkpoint_every: chunks between checkpoints (the last chunk always saves).
        checkpoint_minutes: wall minutes of training after which a checkpoint is due
            as well: at the chunk's end, or after the block running (a partial one).
        progress: show a progress bar (steps/s, ETA from the rate after compilation).
        on_record: called with every metrics record as it is written.
        stop_after: stop after this many chunks in total (tests of ``--resume``).
        devices: shard the runs over this many devices (default: all visible).
        sweep: hyperparameter -> values (``sweep.parse_sweep``): every point trains
            in the same program into ``out_dir/<label>/``, side by side in
            ``out_dir/sweep.md``.
        env: (env, params) of a 'custom:<name>' ``config.env`` (see ``make_train``).

    Returns:
        (final train state, padding included; the metrics records of this call, each
        tagged with its point's label under 'sweep' when sweeping).

    Raises:
        Interrupted: on SIGINT (in the main thread), within about a block of work:
            the files and checkpoints written so far are kept (``saved``: the last
            checkpointed chunk, ``partial``: steps of the next one in a partial
            checkpoint; ``resume=True`` continues from there).
    """
    distributed.initialize_distributed()
    trainer = make_train(config, sweep=sweep, mesh=distributed.make_mesh(devices), env=env)
    memory.check_fits(trainer)
    writer = distributed.is_writer()
    if sweep is None:
        outputs = [RunDir(out_dir, config, resume=resume, force=force, writer=writer)]
        checkpoints, root = outputs[0].checkpoints, None
    else:
        root = SweepDir(out_dir, config, sweep, trainer.layout.points, resume, force, writer)
        outputs, checkpoints = root.runs, root.checkpoints
    partials = midchunk.PartialCheckpoints(checkpoints)
    start, partial_step = (
        resume_point(trainer, outputs, checkpoints, partials) if resume else (0, None)
    )
    say = tqdm.write if writer else lambda line: None
    say(f"run directory: {out_dir}")
    platform = trainer.layout.mesh.devices.flat[0].platform
    if table_line(config, platform) is not None:
        say(f"[{config.method}] {table_line(config, platform)}")
    records = []

    def emit(point: int, record):
        outputs[point].log(record)
        if sweep is not None:
            record = {**record, "sweep": trainer.layout.points[point][0]}
        records.append(record)
        if on_record is not None:
            on_record(record)

    end = config.num_chunks if stop_after is None else min(stop_after, config.num_chunks)
    timer = midchunk.Timer(checkpoint_minutes)
    kept = Kept(saved=start or None)
    bar, chunk, resumed = None, 0, None
    try:
        if partial_step is not None:
            resumed = partials.restore(trainer, partial_step)
            state, kept.partial_blocks = resumed.state, resumed.blocks
            say(
                f"[{config.method}] resuming inside chunk {resumed.chunk} after block "
                f"{resumed.blocks} of {trainer.blocks_per_chunk} (a partial checkpoint)"
            )
        elif start:
            state = restore_state(trainer, checkpoints, start)
        if start >= end:
            say(
                f"[{config.method}] already complete: chunk {start} of {config.num_chunks} "
                "is checkpointed, nothing to train"
            )
            return state, records
        if not start and resumed is None:
            state = interrupt.wait_for(trainer.init)
        for out in outputs:
            out.truncate_after(start)
        lay = trainer.layout
        say(f"[{config.method}] {distributed.describe(lay.mesh, lay.num_runs, lay.padded_runs)}")
        chunk = start + 1
        iteration = start * config.iterations_per_chunk
        if resumed is not None:
            iteration += resumed.blocks * trainer.block_iterations
        estimate = CpuEstimate(config, platform, trainer.block_iterations, iteration)
        t0 = time.perf_counter()
        say(f"[{config.method}] {compiling_line(trainer)}")
        run_block, evaluate = interrupt.wait_for(
            lambda: (trainer.block.lower(state).compile(), trainer.evaluate.lower(state).compile())
        )
        say(f"[{config.method}] compiled in {time.perf_counter() - t0:.1f} s")
        bar = tqdm(
            total=config.total_steps,
            initial=iteration * config.num_envs,
            unit="step",
            disable=not (progress and writer),
            dynamic_ncols=True,
            desc=config.method,
        )

        def on_block(steps: int) -> None:
            bar.update(steps)
            line = estimate.block_done()
            if line is not None:
                bar.write(f"[{config.method}] {line}")

        compiled = {
            "kind": "compile",
            "chunk": start,
            "seconds": time.perf_counter() - t0,
            "devices": trainer.layout.mesh.size,
            "processes": jax.process_count(),
            "platform": platform,
            "runs": trainer.layout.num_runs,
            "padded_runs": trainer.layout.padded_runs,
        }
        for p in range(len(outputs)):
            emit(p, compiled)
        for chunk in range(start + 1, end + 1):
            t0 = time.perf_counter()
            estimate.chunk_started()
            first_iteration = (chunk - 1) * config.iterations_per_chunk
            mid = MidChunk(partials, timer, kept, chunk, t0, resumed)
            resumed = None
            state, logs = _run_chunk(trainer, run_block, state, on_block, mid)
            logs["updates"] = trainer.chunk_updates(first_iteration)
            seconds = mid.seconds()
            for p in range(len(outputs)):
                mine = _point(logs, trainer.layout.point_runs(p))
                emit(p, chunk_record(trainer, mine, chunk, seconds))
            bar.set_postfix(
                steps_s=f"{records[-1]['steps_per_s']:.0f}",
                ret=f"{np.mean(logs['episode_return']):.1f}",
            )
            step = chunk * config.chunk_steps
            if chunk in config.eval_chunks:
                results = evaluate(state)
                interrupt.wait_ready(results)
                results = distributed.fetch(results)
                for p, out in enumerate(outputs):
                    mine = _point(results, trainer.layout.point_runs(p))
                    out.save_eval(step, eval_arrays(trainer, mine, step))
                    record = eval_record(trainer, mine, chunk, step)
                    emit(p, record)
                    if writer:
                        means = " ".join(
                            f"{label} {np.mean(record[key]):{fmt}}"
                            for key, label, fmt in trainer.evaluation.headline
                        )
                        bar.write(f"[{out.method}] step {step}: {means}")
            if chunk % checkpoint_every == 0 or chunk == end or timer.due():
                checkpoints.save(chunk, state)
                kept.saved, kept.partial_blocks = chunk, 0
                timer.reset()
            interrupt.check()
        if root is not None:
            _write_summary(root, writer)
        if end == config.num_chunks:
            checkpoints.manager.wait_until_finished()
            partials.discard(writer)
    except Interrupted:
        partial = kept.partial_blocks * trainer.block_iterations * config.num_envs
        raise Interrupted(kept.saved, chunk, config.num_chunks, partial) from None
    finally:
        if bar is not None:
            bar.close()
        for out in outputs:
            out.close()
        checkpoints.close()
        partials.close()
    return state, records


def compiling_line(trainer: Trainer) -> str:
    """What is compiling, and whether a rerun of this shape will load it from JAX's
    persistent compilation cache."""
    cache = jax.config.jax_compilation_cache_dir
    where = f"cached in {cache}" if cache else "compile cache off"
    return (
        f"compiling the training block ({trainer.block_iterations} iterations of "
        f"{trainer.layout.padded_runs} runs) and the evaluation ({where})..."
    )


def resume_point(
    trainer: Trainer,
    outputs: list[RunDir],
    checkpoints: Checkpoints,
    partials: midchunk.PartialCheckpoints,
) -> tuple[int, int | None]:
    """Where a resume starts: (chunks done, the iteration of a usable partial checkpoint
    inside the next chunk or None). ``RunDirError`` (nothing changed) for metrics of
    trained chunks without any checkpoint: retraining would replace them."""
    trained = [c for out in outputs for c in out.trained_chunks()]  # reads every line
    latest = checkpoints.latest() or 0
    partial = partials.usable(trainer, latest)
    if partial is not None:
        return partial // trainer.config.iterations_per_chunk, partial
    if trained and not latest:
        raise RunDirError(
            f"{checkpoints.path} holds no checkpoint but metrics.jsonl records chunks up "
            f"to {max(trained)}: restore the checkpoints, or retrain with --force"
        )
    return latest, None


@dataclass
class Kept:
    """What an interrupt keeps: the chunks checkpointed (1..saved; None: none) and the
    blocks of chunk ``saved + 1`` in a partial checkpoint."""

    saved: int | None = None
    partial_blocks: int = 0


class MidChunk:
    """Chunk ``chunk``'s partial checkpoints: due by ``timer``, saved into ``partials``,
    recorded in ``kept``; ``t0``: its start (``time.perf_counter``); ``resumed``: the
    ``midchunk.Partial`` it continues."""

    def __init__(self, partials, timer, kept: Kept, chunk: int, t0: float, resumed=None):
        self.partials, self.timer, self.kept, self.t0 = partials, timer, kept, t0
        self.chunk, self.resumed = chunk, resumed
        self.before = 0.0 if resumed is None else resumed.seconds

    def seconds(self) -> float:
        """The chunk's wall time so far, blocks before a resume included."""
        return self.before + time.perf_counter() - self.t0

    def save(self, state, sums: dict, blocks: int) -> None:
        """Save the state after ``blocks`` blocks and their summed logs ``sums``."""
        self.partials.save(state, sums, self.seconds())
        self.kept.saved, self.kept.partial_blocks = self.chunk - 1 or None, blocks
        self.timer.reset()


def _fetch(tree):
    """A block's sums on the host, waiting interruptibly."""
    interrupt.wait_ready(tree)
    return distributed.fetch(tree)


def _run_chunk(trainer: Trainer, run_block, state: TrainState, on_block, mid: MidChunk):
    """One chunk as ``blocks_per_chunk`` compiled blocks (those after ``mid.resumed``'s
    when it continues one); ``on_block(steps)`` after each (the progress bar). The next
    block is queued before the last one's sums are fetched, so the device never waits
    for the host, except when a partial checkpoint is due (``mid.timer``): then after
    the block, with the state and the chunk's running sum. The waits raise
    ``Interrupted`` on SIGINT. Returns (state, the chunk's host logs)."""
    steps = trainer.block_iterations * trainer.config.num_envs
    blocks = trainer.blocks_per_chunk
    done, sums = (0, []) if mid.resumed is None else (mid.resumed.blocks, [mid.resumed.sums])
    pending = None
    for block in range(done + 1, blocks + 1):
        state, block_sums = run_block(state)
        if pending is not None:
            sums.append(_fetch(pending))
            on_block(steps)
        pending = block_sums
        if block < blocks and mid.timer.due():
            sums = [midchunk.add_sums([*sums, _fetch(pending)])]
            on_block(steps)
            pending = None
            mid.save(state, sums[0], block)
    if pending is not None:
        sums.append(_fetch(pending))
        on_block(steps)
    return state, jax.tree.map(np.asarray, combine(sums))


def _write_summary(root: SweepDir, writer: bool) -> None:
    """sweep.md and sweep.csv from every point's metrics.jsonl; print the table."""
    header, rows = sweep_summary.summary({out.label: out.records() for out in root.runs})
    table = sweep_summary.markdown(header, rows)
    root.write("sweep.md", f"# Sweep\n\nLast evaluation, mean +/- std over seeds.\n\n{table}")
    root.write("sweep.csv", sweep_summary.csv(header, rows))
    if writer:
        tqdm.write(table.rstrip())


def restore(
    run_dir, chunk: int | None = None, *, devices: int | None = None
) -> tuple[Trainer, TrainState, int]:
    """Load a run's config and its (latest) checkpoint: (trainer, state, chunk).

    ``run_dir`` is a run directory or one point of a sweep (``OUT/lr=0.0003``: its
    seeds are taken from the sweep's shared checkpoint). The state is laid out over
    ``devices`` devices (default: all visible), whatever the layout it was saved with.
    """
    path = Path(run_dir)
    config = read_config(path / "config.json")
    distributed.initialize_distributed()
    trainer = make_train(config, mesh=distributed.make_mesh(devices))
    if (path / "checkpoints").exists() or not (path.parent / SWEEP_FILE).exists():
        checkpoints, runs = Checkpoints(path / "checkpoints"), None
    else:
        spec = read_sweep(path.parent)
        if path.name not in spec["points"]:
            raise FileNotFoundError(f"{path} is not a point of the sweep in {path.parent}")
        point = trainer.layout.point_runs(spec["points"].index(path.name))
        checkpoints = Checkpoints(path.parent / "checkpoints")
        runs = range(point.start, point.stop)
    chunk = checkpoints.latest() if chunk is None else chunk
    if chunk is None:
        checkpoints.close()
        raise FileNotFoundError(f"{path} has no checkpoint")
    try:
        state = restore_state(trainer, checkpoints, chunk, runs)
    finally:
        checkpoints.close()
    return trainer, state, chunk


def reconfigured(trainer: Trainer, what: str, variants: dict | None = None, **changes) -> Trainer:
    """``trainer`` rebuilt with ``TrainConfig`` fields changed (e.g. ``eval_trials``) and,
    given ``variants``, its task's variant fields swapped for them (``with_variants``:
    the run's targets and episode time stay), to evaluate a state it saved under other
    conditions.

    Raises:
        ConfigError: the changed config is invalid, or its env observes another number
            of inputs than the trained agent takes (``what`` names the change in the
            message, e.g. ``"--task obstacles"``).
    """
    if variants is not None:
        changes["task"] = with_variants(trainer.config.task, variants)
    new = make_train(validate(dataclasses.replace(trainer.config, **changes)))
    if new.env.obs_dim != trainer.env.obs_dim:
        raise ConfigError(
            f"{what} observes {new.env.obs_dim} inputs but the run's agent takes "
            f"{trainer.env.obs_dim}: evaluate it on a task with the same observation"
        )
    return new
