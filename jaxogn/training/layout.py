"""The run axis: which run is which seed of which sweep point, its keys and
hyperparameters, its padding to the device count and its shardings.

Run ``p * S + i`` is sweep point p's seed i (S seeds per point) and uses
``split(PRNGKey(seed), S)[i]``, the key of seed i of the separate run. The axis is
sharded over a 1-D mesh (``jaxogn.training.distributed``) and padded to a multiple of
its device count with runs of keys ``split(PRNGKey(seed), S + P)[S:]``; outputs for the
host hold the real runs only.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh

from jaxogn.config import TrainConfig, hparams_of
from jaxogn.training import distributed


@dataclass(frozen=True)
class RunLayout:
    """The run axis of one compiled program.

    Attributes:
        points: (label, config) per sweep point (one unlabelled point without a sweep).
        num_seeds: seeds per point.  mesh: the devices of the axis.
    """

    points: tuple[tuple[str, TrainConfig], ...]
    num_seeds: int
    mesh: Mesh

    @property
    def num_runs(self) -> int:
        """Real runs: sweep points x seeds."""
        return len(self.points) * self.num_seeds

    @property
    def padded_runs(self) -> int:
        """Length of the run axis: ``num_runs`` up to a multiple of the device count."""
        return distributed.padded(self.num_runs, self.mesh)

    def point_runs(self, point: int) -> slice:
        """The runs of sweep point ``point`` (its seeds in order); of any point of a
        sweep whose points have this layout's seeds (``runner.restore``)."""
        return slice(point * self.num_seeds, (point + 1) * self.num_seeds)

    def run_keys(self, key) -> jnp.ndarray:
        """Raw key data of every run (padded_runs, 2) (see the module docstring)."""
        s, pad = self.num_seeds, self.padded_runs - self.num_runs
        keys = jnp.tile(jax.random.split(key, s), (len(self.points), 1))
        return jnp.concatenate([keys, jax.random.split(key, s + pad)[s:]])

    def run_hparams(self) -> dict[str, np.ndarray]:
        """Every run's ``HPARAMS`` (padded_runs,) float32; padding takes point 0's."""
        values = [hparams_of(c.agent, c.repr, c.task) for _, c in self.points]
        per_run = [v for v in values for _ in range(self.num_seeds)]
        per_run += [values[0]] * (self.padded_runs - self.num_runs)
        return {n: np.asarray([v[n] for v in per_run], np.float32) for n in values[0]}

    def shardings(self, state_type: Callable, runs_field: str):
        """Shardings of a state ``state_type(**{runs_field: ..., 'iteration': ...})``:
        the runs split over the mesh, the shared counter replicated."""
        return state_type(
            **{
                runs_field: distributed.run_sharding(self.mesh),
                "iteration": distributed.replicated(self.mesh),
            }
        )

    def abstract(self, shape, runs: int | None = None):
        """``jax.ShapeDtypeStruct`` leaves of a run-axis state of shape ``shape`` (an
        ``eval_shape`` of it, with ``seeds`` and ``iteration``): this layout's, or, given
        ``runs``, a state of ``runs`` runs replicated on every device (to restore a
        checkpoint saved with another layout)."""
        whole = distributed.replicated(self.mesh)
        if runs is None:
            runs, sharding = self.padded_runs, distributed.run_sharding(self.mesh)
        else:
            sharding = whole
        seeds = jax.tree.map(
            lambda x: jax.ShapeDtypeStruct((runs, *x.shape[1:]), x.dtype, sharding=sharding),
            shape.seeds,
        )
        iteration = jax.ShapeDtypeStruct((), shape.iteration.dtype, sharding=whole)
        return shape.replace(seeds=seeds, iteration=iteration)

    def real(self, tree):
        """The real runs of a run-axis pytree, replicated (small outputs for the host)."""
        tree = jax.tree.map(lambda x: x[: self.num_runs], tree)
        return jax.lax.with_sharding_constraint(tree, distributed.replicated(self.mesh))

    def take(self, state, runs: Sequence[int], sharding):
        """A state of this layout from runs ``runs`` (its ``num_runs`` real runs, in
        order) of a state of any layout; padding runs are copies of the first."""
        runs = tuple(int(r) for r in runs)
        if len(runs) != self.num_runs:
            raise ValueError(f"take_runs needs {self.num_runs} runs, got {len(runs)}")
        index = np.asarray(runs + runs[:1] * (self.padded_runs - len(runs)))

        def pick(state):
            return state.replace(seeds=jax.tree.map(lambda x: x[index], state.seeds))

        return jax.jit(pick, out_shardings=sharding)(state)
