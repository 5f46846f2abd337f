"""A representation declared in a test file, never in the package: one registration
(``jaxogn.kinds.register_representation``) makes it a method that trains, sweeps one
of its hyperparameters, exports to .npz and has a row in ``jaxogn cost``. The fixture
unregisters it, so other tests never see it."""

import contextlib
import dataclasses
from typing import ClassVar

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from tiny_runs import TINY_CHUNKS, lines, tiny_config, train_chunks

from jaxogn.cli import main as cli
from jaxogn.config import hparam_table, make_config
from jaxogn.experiment import runner
from jaxogn.export import export_agent
from jaxogn.export_numpy_loader import load_policy
from jaxogn.kinds import REPRESENTATIONS, ReprSpec, register_representation
from jaxogn.kinds import unregister_representation as unregister
from jaxogn.methods import Method, cost_methods
from jaxogn.representations.base import LatentRepresentation
from jaxogn.training.sweep import sweepable
from jaxogn.training.trainer import make_train


@dataclasses.dataclass(frozen=True)
class Linear(LatentRepresentation):
    """z = W o + b; the auxiliary loss t mean(z^2), t the run's ``repr_temperature``."""

    _target_names: ClassVar[tuple[str, ...]] = ("encoder",)

    def _modules(self):
        return {"encoder": (nn.Dense(self.config.latent_dim), self.obs_dim)}

    def _forward(self, online, target, obs, action, next_obs, key, hparams=None):
        z = self._embed(online, obs, None)
        t = self.config.temperature if hparams is None else hparams["repr_temperature"]
        return z, t * jnp.mean(jnp.square(z)), {}

    def export_encoder(self, graph, encoder):
        graph.dense("repr/encoder", encoder)


SPEC = ReprSpec("linear", "Linear", Linear, {"latent_dim": 8}, hparams=("temperature",))


@contextlib.contextmanager
def registered(spec: ReprSpec):
    """``spec`` registered inside the block, unregistered after it."""
    register_representation(spec)
    try:
        yield spec
    finally:
        unregister(spec.kind)


def last_repr_loss(run_dir):
    """The per-seed representation loss of a run directory's last chunk record."""
    chunks = [r for r in lines(run_dir) if r["kind"] == "chunk"]
    return chunks[-1]["losses"]["repr_loss"]


@pytest.fixture(scope="module")
def toy():
    with registered(SPEC) as spec:
        yield spec


def test_registration_is_undone():
    with registered(dataclasses.replace(SPEC, kind="linear2", display="Linear2")):
        assert Method.parse("TD3-Linear2") == Method("td3", "linear2")
    assert "linear2" not in REPRESENTATIONS and "repr_temperature" not in hparam_table()
    with pytest.raises(ValueError, match="unknown method"):
        Method.parse("td3-linear2")


def test_the_declaration_names_a_method_and_its_config(toy):
    assert Method.parse("SAC-Linear/TC") == Method("sac", "linear", "tc")
    assert Method("dqn", "linear").slug == "dqn-linear"
    config = make_config("td3", "linear")
    assert config.repr.latent_dim == 8 and config.method == "TD3-Linear"
    assert hparam_table()["repr_temperature"] == ("repr", "temperature")
    assert "repr_temperature" in sweepable()


def test_it_trains(toy):
    trainer = make_train(tiny_config("td3", "linear"))
    start = trainer.init()
    state, logs = train_chunks(trainer, start, TINY_CHUNKS)
    losses = logs[-1]["losses"]["repr_loss"]
    assert np.all(np.isfinite(losses)) and np.all(losses > 0)
    before, after = (s.seeds.agent.params["repr"]["encoder"]["kernel"] for s in (start, state))
    assert not np.allclose(before, after)


def test_it_sweeps_its_hyperparameter_and_exports(toy, tmp_path):
    config = tiny_config("td3", "linear")
    sweep = {"repr_temperature": [0.5, 2.0]}
    state, _ = runner.run(config, tmp_path / "sweep", sweep=sweep, progress=False)
    agent = state.seeds.agent
    np.testing.assert_array_equal(
        agent.hparams["repr_temperature"], np.float32([0.5] * 2 + [2.0] * 2)
    )
    loss = {t: last_repr_loss(tmp_path / "sweep" / f"repr_temperature={t}") for t in (0.5, 2.0)}
    assert not np.allclose(loss[0.5], loss[2.0])

    one = jax.tree.map(lambda x: np.asarray(x[0]), agent)
    trainer = make_train(config)
    out = export_agent(trainer.agent, one, trainer.env, "npz", tmp_path / "p.npz", config.method)
    obs = np.random.default_rng(0).uniform(-1, 1, (64, trainer.env.obs_dim)).astype(np.float32)
    act = jax.jit(lambda s, o: trainer.agent.act(s, o, jax.random.PRNGKey(0), 1.0, False))
    policy = load_policy(out)
    np.testing.assert_allclose(policy(obs), np.asarray(act(one, obs)), rtol=0, atol=1e-5)
    assert policy.meta["representation"] == "linear" and policy.meta["method"] == "TD3-Linear"


def test_it_has_rows_in_the_cost_table(toy, capsys):
    assert Method("dqn", "linear") in cost_methods() and Method("td3", "linear") in cost_methods()
    assert cli.main(["cost"]) == 0
    out = capsys.readouterr().out
    assert "| TD3-Linear |" in out and "| DQN-Linear |" in out and "| TD3-AmelPredSto |" in out
