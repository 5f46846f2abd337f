"""The tiny training run that the run-directory, sweep and device tests share, and
helpers that compare two runs: their metrics records, or two pytrees leaf by leaf."""

import json

import jax
import numpy as np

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
