"""The host loop around the compiled trainer: chunks, evaluations, checkpoints, logs.

Nothing crosses to the host inside a chunk; between chunks the loop fetches the
chunk's logs (one transfer), writes a ``metrics.jsonl`` line, evaluates at the
protocol's checkpoints, saves orbax checkpoints and advances the progress bar.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import jax
import numpy as np
from tqdm.auto import tqdm

from jaxogn.config import TrainConfig
from jaxogn.evaluate import summarise
from jaxogn.rundir import RunDir
from jaxogn.train import Trainer, TrainState, make_train

#: Per-step arrays stored at reduced precision (trajectories for figures).
_HALF = ("positions", "yaw")


def eval_arrays(trainer: Trainer, results: dict, step: int) -> dict[str, np.ndarray]:
    """Evaluation results (seeds, targets, trials, ...) as the npz file's arrays."""
    out = {k: np.asarray(v, np.float16 if k in _HALF else None) for k, v in results.items()}
    task = trainer.env.task
    out.update(
        targets=np.asarray(task.targets), start=np.asarray(task.start_pos), step=np.asarray(step)
    )
    return out


def eval_record(trainer: Trainer, results: dict, chunk: int, step: int) -> dict:
    """The metrics.jsonl line of an evaluation (per-seed SR, SPL, DTS, return)."""
    summary = summarise(results, trainer.env)
    record = {"kind": "eval", "chunk": chunk, "step": step}
    record.update({k: np.asarray(v).tolist() for k, v in summary.items()})
    return record


def chunk_record(trainer: Trainer, logs: dict, chunk: int, seconds: float) -> dict:
    """The metrics.jsonl line of a chunk (losses and episode stats per seed); ``logs``
    are host arrays, ``seconds`` the chunk's wall time without compilation."""
    cfg = trainer.config
    updates = float(logs["updates"])
    return {
        "kind": "chunk",
        "chunk": chunk,
        "step": chunk * cfg.chunk_steps,
        "seconds": seconds,
        "steps_per_s": cfg.chunk_steps * cfg.num_seeds / seconds,
        "updates_per_s": updates * cfg.num_seeds / seconds,
        "losses": {k: np.asarray(v).tolist() for k, v in logs["losses"].items()},
        "episodes": np.asarray(logs["episodes"]).tolist(),
        "episode_return": np.asarray(logs["episode_return"]).tolist(),
        "episode_success": np.asarray(logs["episode_success"]).tolist(),
    }


def run(
    config: TrainConfig,
    out_dir,
    *,
    resume: bool = False,
    force: bool = False,
    checkpoint_every: int = 5,
    progress: bool = True,
    on_record: Callable[[dict], None] | None = None,
    stop_after: int | None = None,
) -> tuple[TrainState, list[dict]]:
    """Train ``config`` into ``out_dir`` (see ``jaxogn.rundir`` for the layout).

    Args:
        resume: continue from the last checkpoint of ``out_dir``.
        force: delete an existing run in ``out_dir`` first.
        checkpoint_every: chunks between checkpoints (the last chunk always saves).
        progress: show a progress bar (steps/s, ETA).
        on_record: called with every metrics record as it is written.
        stop_after: stop after this many chunks in total (tests of ``--resume``).

    Returns:
        (final train state, the metrics records of this call).
    """
    trainer = make_train(config)
    rundir = RunDir(out_dir, config, resume=resume, force=force)
    state = trainer.init()
    start = 0
    if resume:
        latest = rundir.latest_chunk()
        if latest is not None:
            state = rundir.restore_checkpoint(state, latest)
            start = latest
        rundir.truncate_after(start)
    end = config.num_chunks if stop_after is None else min(stop_after, config.num_chunks)
    bar = tqdm(
        total=config.total_steps,
        initial=start * config.chunk_steps,
        unit="step",
        disable=not progress,
        dynamic_ncols=True,
        desc=config.method,
    )
    records = []

    def emit(record):
        rundir.log(record)
        records.append(record)
        if on_record is not None:
            on_record(record)

    try:
        t0 = time.perf_counter()
        run_chunk = trainer.chunk.lower(state).compile()
        evaluate = trainer.evaluate.lower(state).compile()
        emit({"kind": "compile", "chunk": start, "seconds": time.perf_counter() - t0})
        for chunk in range(start + 1, end + 1):
            t0 = time.perf_counter()
            state, logs = run_chunk(state)
            logs = jax.device_get(logs)
            record = chunk_record(trainer, logs, chunk, time.perf_counter() - t0)
            emit(record)
            bar.update(config.chunk_steps)
            bar.set_postfix(
                steps_s=f"{record['steps_per_s']:.0f}",
                ret=f"{np.mean(record['episode_return']):.1f}",
            )
            step = chunk * config.chunk_steps
            if chunk in config.eval_chunks:
                results = evaluate(state)
                rundir.save_eval(step, eval_arrays(trainer, results, step))
                record = eval_record(trainer, results, chunk, step)
                emit(record)
                bar.write(
                    f"[{config.method}] step {step}: SR {np.mean(record['sr']):.2f} "
                    f"SPL {np.mean(record['spl']):.2f} DTS {np.mean(record['dts']):.3f} "
                    f"return {np.mean(record['return']):.1f}"
                )
            if chunk % checkpoint_every == 0 or chunk == end:
                rundir.save_checkpoint(chunk, state)
    finally:
        bar.close()
        rundir.close()
    return state, records


def restore(run_dir, chunk: int | None = None) -> tuple[Trainer, TrainState, int]:
    """Load a run's config and its (latest) checkpoint: (trainer, state, chunk)."""
    import json

    path = Path(run_dir)
    saved = json.loads((path / "config.json").read_text())
    config = TrainConfig.from_dict({k: v for k, v in saved.items() if k in TrainConfig().to_dict()})
    trainer = make_train(config)
    rundir = RunDir(path, config, resume=True, writer=False)
    chunk = rundir.latest_chunk() if chunk is None else chunk
    if chunk is None:
        raise FileNotFoundError(f"{path} has no checkpoint")
    state = rundir.restore_checkpoint(trainer.init(), chunk)
    rundir.close()
    return trainer, state, chunk
