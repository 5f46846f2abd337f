"""The one tiny training shape that every test needing a trainer uses (``TINY``; a test
that needs another shape says why), the way those tests drive a trainer
(``train_chunks``: the compiled blocks that ``runner.run`` runs, so a direct test and a
run-directory test of the same config compile one program between them, through the
persistent compilation cache), and helpers that compare two runs: their metrics
records, or two pytrees leaf by leaf.

``conftest.py`` builds and trains each algorithm x representation at this shape once per
session (fixtures ``tiny_trainer`` and ``tiny_training``)."""

import json

import jax
import numpy as np

from jaxogn.config import make_config
from jaxogn.training.trainer import combine

#: Two chunks of 2 seeds: 100 random-action transitions, then 100 with an update each,
#: on two targets and 3 s episodes.
TINY = dict(
    num_seeds=2,
    total_steps=200,
    chunk_steps=100,
    learning_starts=100,
    buffer_capacity=256,
    eval_chunks=(2,),
    eval_trials=1,
    task={"targets": [[0.6, 0.0, 1.0], [-0.9, 0.0, 1.0]], "episode_time": 3.0},
)
#: Chunks of a ``TINY`` run (``runner.run`` runs this many; ``tiny_training`` may run on).
TINY_CHUNKS = 2


def tiny_toml(eval_chunks=(2,), agent: str = "") -> str:
    """``TINY`` as a TOML config file (``jaxogn train --config``) of TD3 without a
    representation at the smoke preset, evaluating after ``eval_chunks``; ``agent``:
    more fields of its agent table (e.g. ``'gamma = 0.97'``)."""

    def value(v) -> str:
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + " }"
        return json.dumps(list(v) if isinstance(v, tuple) else v)

    run = {**TINY, "eval_chunks": eval_chunks}
    lines = ['preset = "smoke"', *(f"{k} = {value(v)}" for k, v in run.items())]
    agent_table = ", ".join(['algo = "td3"', *([agent] if agent else [])])
    return "\n".join([*lines, f"agent = {{ {agent_table} }}", 'repr = { kind = "none" }', ""])


#: float32 round-off between programs that vectorise differently.
CLOSE = dict(rtol=1e-3, atol=1e-3)
TIMING = ("seconds", "steps_per_s", "updates_per_s")


def lines(path):
    """The records of ``path/metrics.jsonl``."""
    return [json.loads(x) for x in (path / "metrics.jsonl").read_text().splitlines()]


def deterministic(records):
    """Metrics records without compile lines and wall-clock fields."""
    return [
        {k: v for k, v in r.items() if k not in TIMING} for r in records if r["kind"] != "compile"
    ]


def per_seed(records):
    """Every per-seed value of the records (chunk losses and stats, evaluation metrics
    overall and per target) in a fixed order, one row per seed: (seeds, n)."""
    columns = []
    for r in records:
        for k in sorted(r):
            v = r[k]
            for x in [v[n] for n in sorted(v)] if isinstance(v, dict) else [v]:
                if isinstance(x, list):
                    columns.append(np.asarray(x, float).reshape(len(x), -1))
    return np.concatenate(columns, axis=1)


#: The two loops' round-off after ~100 updates, relative to a leaf's largest magnitude.
#: Adam turns round-off in a near-zero gradient into a step of up to the learning rate,
#: so small leaves (biases) drift most: 4e-3 of the actor's first bias measured on an
#: AVX2 CPU (AMD EPYC, 2026-12-21; the unaligned schedule), under 1e-4 on the Intel
#: development CPU. A wrong gate or key moves a leaf by O(1) of its scale.
LOOP_ROUNDOFF = 1e-2


def assert_trees_close(want, got, tol):
    """Every leaf of ``got`` within ``tol`` of ``want``'s, relative to that leaf's largest
    magnitude (round-off scale; a wrong gate or key moves leaves by O(1) of that)."""
    for (path, a), b in zip(
        jax.tree_util.tree_flatten_with_path(want)[0], jax.tree.leaves(got), strict=True
    ):
        a, b = np.asarray(a, float), np.asarray(b, float)
        scale = np.max(np.abs(a)) if a.size else 0.0
        np.testing.assert_allclose(
            b, a, rtol=0, atol=tol * scale + 1e-7, err_msg=jax.tree_util.keystr(path)
        )


def tiny_config(algo="td3", rep="none", **run):
    """The smoke preset at the ``TINY`` shape (``run``: further run-field overrides, which
    make another program: say why where a test passes any)."""
    return make_config(algo, rep, "smoke", **{**TINY, **run})


def tiny_updates(config):
    """Gradient updates in each chunk after the first of a ``TINY`` run (the first is
    random actions): an update call every ``train_freq`` of the chunk's 100 iterations
    (DQN 4, the others 1), ``gradient_steps`` each."""
    return TINY["chunk_steps"] // config.agent.train_freq * config.agent.gradient_steps


def train_chunks(trainer, state, chunks):
    """``chunks`` chunks from ``state`` as ``runner.run`` runs them (the trainer's
    compiled ``block``, ``blocks_per_chunk`` times, logs combined on the host); returns
    (state, [host logs per chunk]). Beyond ``num_chunks`` the run simply goes on (DQN's
    epsilon stays at its final value)."""
    logs = []
    for _ in range(chunks):
        start = int(state.iteration)
        sums = []
        for _ in range(trainer.blocks_per_chunk):
            state, block_sums = trainer.block(state)
            sums.append(jax.device_get(block_sums))
        log = jax.tree.map(np.asarray, combine(sums))
        log["updates"] = trainer.chunk_updates(start)
        logs.append(log)
    return state, logs
