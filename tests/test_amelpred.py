"""Representations: losses against NumPy / closed forms, parameter counts of the paper,
gradient isolation of the targets, Polyak updates, one-hot actions, training signal,
jit and vmap."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from jaxogn.agents.registry import make_representation
from jaxogn.config import ConfigError, ReprConfig
from jaxogn.representations.losses import (
    diagonal_gaussian_kl,
    info_nce,
    normalised_l2,
    squared_l2,
)

LEARNED = ("amelpred-det", "amelpred-sto", "spr", "ni")
KINDS = ("none", *LEARNED)
OBS, ACT, BATCH = 6, 3, 16
SEEDS = 3


def small_config(kind: str, **overrides) -> ReprConfig:
    """The kind's defaults at toy widths (fast on CPU)."""
    base = ReprConfig.defaults(kind)
    return dataclasses.replace(base, latent_dim=8, hidden_dim=32, model_hidden_dim=32, **overrides)


def tree_abs_sum(tree) -> float:
    return float(sum(jnp.sum(jnp.abs(x)) for x in jax.tree.leaves(tree)))


def count(tree) -> int:
    return sum(int(np.prod(x.shape)) for x in jax.tree.leaves(tree))


def probe(rep, params, batch, key):
    """Everything the interface tests inspect, from one set of params and one key."""
    obs, action, next_obs = batch
    online, target = params.online, params.target
    other = jax.tree.map(lambda x: 0.5 * x + 0.1, target)  # a target unlike the online

    def forward(on, tg):
        return rep.forward(on, tg, obs, action, next_obs, key)

    def feature_sum(fn):
        return lambda on, tg, o: jnp.sum(jnp.sin(fn(on, tg, o)))

    z, loss, metrics = forward(online, target)
    return {
        "z": z,
        "loss": loss,
        "metrics": metrics,
        "loss_grads": jax.grad(lambda on, tg: forward(on, tg)[1], (0, 1))(online, target),
        "z_grads": jax.grad(lambda on, tg: jnp.sum(jnp.sin(forward(on, tg)[0])), (0, 1))(
            online, target
        ),
        "actor_grads": jax.grad(feature_sum(rep.actor_features), (0, 1, 2))(online, target, obs),
        "td_grads": jax.grad(feature_sum(rep.target_features), (0, 1, 2))(online, target, obs),
        "encode": rep.encode(online, obs),
        "encode_key": rep.encode(online, obs, key),
        "encode_other_key": rep.encode(online, obs, jax.random.fold_in(key, 1)),
        "encode_other": rep.encode(other, obs),
        "actor": rep.actor_features(online, target, obs),
        "td": rep.target_features(online, target, obs),
        "actor_other": rep.actor_features(online, other, obs),
        "td_other": rep.target_features(online, other, obs),
        "polyak": rep.update_target(
            jax.tree.map(lambda x: x + 1.0, online), target, rep.config.tau
        ),
    }


def seeded(rep, key, batch):
    """init and forward for one seed (vmapped over keys)."""
    params = rep.init(key)
    z, loss, metrics = rep.forward(params.online, params.target, *batch, key)
    return params, z, loss, metrics


@pytest.fixture(scope="module")
def batch():
    k1, k2, k3 = jax.random.split(jax.random.key(42), 3)
    obs = jax.random.normal(k1, (BATCH, OBS))
    action = jax.random.uniform(k2, (BATCH, ACT), minval=-1, maxval=1)
    next_obs = jax.random.normal(k3, (BATCH, OBS))
    return obs, action, next_obs


@pytest.fixture(scope="module")
def computed(batch):
    """kind -> dict(rep, keys, seeds = jit(vmap(seeded)) outputs over SEEDS keys,
    params = seed 0's params, probe = jit(probe) of seed 0), continuous actions."""
    out = {}
    for i, kind in enumerate(KINDS):
        rep = make_representation(small_config(kind), OBS, ACT, discrete=False)
        keys = jax.random.split(jax.random.key(i), SEEDS)
        seeds = jax.jit(jax.vmap(lambda k, rep=rep: seeded(rep, k, batch)))(keys)
        params = jax.tree.map(lambda x: x[0], seeds[0])
        out[kind] = {
            "rep": rep,
            "keys": keys,
            "seeds": seeds,
            "params": params,
            "probe": jax.jit(lambda p, k, rep=rep: probe(rep, p, batch, k))(params, keys[0]),
        }
    return out


# ------------------------------------------------------------------------------ losses


def np_info_nce(q, k, temperature):
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    k = k / np.linalg.norm(k, axis=-1, keepdims=True)
    logits = q @ k.T / temperature
    m = logits.max(axis=1, keepdims=True)
    lse = np.log(np.exp(logits - m).sum(axis=1)) + m[:, 0]
    loss = np.mean(lse - np.diag(logits))
    accuracy = np.mean(np.argmax(logits, axis=1) == np.arange(len(q)))
    return loss, accuracy


@pytest.mark.parametrize("temperature", [0.05, 0.1, 0.5, 2.0])
def test_info_nce_matches_numpy(temperature):
    rng = np.random.default_rng(0)
    q = rng.normal(size=(24, 8)).astype(np.float32) * 3.0
    k = (q + rng.normal(size=(24, 8)) * 1.5).astype(np.float32)
    loss, accuracy = info_nce(jnp.asarray(q), jnp.asarray(k), temperature)
    ref_loss, ref_accuracy = np_info_nce(q.astype(np.float64), k.astype(np.float64), temperature)
    np.testing.assert_allclose(float(loss), ref_loss, rtol=1e-5, atol=1e-5)
    assert float(accuracy) == pytest.approx(ref_accuracy)


def test_info_nce_near_its_bound_for_matching_keys_and_large_for_shuffled():
    """Orthogonal keys, q_i = k_i (any scale): logits 1/T on the diagonal, 0 elsewhere,
    so the loss is log(1 + (B - 1) e^{-1/T}) ~ 0; with q_i = k_{i+1} the positive logit
    is 0 and the loss is log(e^{1/T} + B - 1) ~ 1/T."""
    B, T = 16, 0.1
    keys = np.eye(B, 20) * np.linspace(0.5, 3.0, B)[:, None]
    loss, accuracy = info_nce(jnp.asarray(keys * 2.0), jnp.asarray(keys), T)
    assert float(loss) == pytest.approx(np.log1p((B - 1) * np.exp(-1 / T)), rel=1e-3)
    assert float(loss) < 1e-3
    assert float(accuracy) == 1.0
    shuffled, accuracy = info_nce(jnp.asarray(np.roll(keys, 1, axis=0)), jnp.asarray(keys), T)
    assert float(shuffled) == pytest.approx(np.log(np.exp(1 / T) + B - 1), rel=1e-4)
    assert float(accuracy) == 0.0


def test_gaussian_kl_closed_form_and_zero_for_identical():
    rng = np.random.default_rng(1)
    mp, mq = rng.normal(size=(2, 5, 7))
    sp, sq = rng.uniform(0.1, 2.0, size=(2, 5, 7))
    expected = np.sum(np.log(sq / sp) + (sp**2 + (mp - mq) ** 2) / (2 * sq**2) - 0.5, axis=-1)
    kl = diagonal_gaussian_kl(*(jnp.asarray(x, jnp.float32) for x in (mp, sp, mq, sq)))
    assert kl.shape == (5,)
    np.testing.assert_allclose(np.asarray(kl), expected, rtol=1e-4, atol=1e-5)
    same = diagonal_gaussian_kl(*(jnp.asarray(x, jnp.float32) for x in (mp, sp, mp, sp)))
    np.testing.assert_allclose(np.asarray(same), 0.0, atol=1e-5)


def test_spr_loss_is_twice_two_minus_two_cos():
    rng = np.random.default_rng(2)
    y, y_hat = rng.normal(size=(2, 10, 6)) * rng.uniform(0.01, 5.0, size=(2, 10, 1))
    cos = np.sum(y * y_hat, -1) / (np.linalg.norm(y, axis=-1) * np.linalg.norm(y_hat, axis=-1))
    loss = normalised_l2(jnp.asarray(y, jnp.float32), jnp.asarray(y_hat, jnp.float32))
    assert float(loss) == pytest.approx(np.mean(2 * (2 - 2 * cos)), rel=1e-5)
    # Below the 1e-3 floor a vector is divided by 1e-3 instead of its norm.
    tiny = np.array([[6e-5, 8e-5, 0.0]])  # norm 1e-4 -> normalised to (0.06, 0.08, 0)
    unit = np.array([[0.0, 0.0, 2.0]])  # -> (0, 0, 1)
    loss = normalised_l2(jnp.asarray(tiny, jnp.float32), jnp.asarray(unit, jnp.float32))
    assert float(loss) == pytest.approx(2 * (0.06**2 + 0.08**2 + 1.0), rel=1e-5)


def test_ni_loss_is_squared_l2_summed_over_dims():
    rng = np.random.default_rng(3)
    p, t = rng.normal(size=(2, 9, 5))
    loss = squared_l2(jnp.asarray(p, jnp.float32), jnp.asarray(t, jnp.float32))
    assert float(loss) == pytest.approx(np.mean(np.sum((p - t) ** 2, axis=-1)), rel=1e-5)


# ----------------------------------------------------------------------- architecture


def dense_params(n_in, n_out):
    return n_in * n_out + n_out


def test_parameter_counts_of_the_paper_and_baselines():
    """obs 18, latent 32, hidden 512 (the defaults): the paper's module sizes."""
    shapes = {}
    for kind, action_dim, discrete in [
        ("amelpred-det", 4, False),
        ("amelpred-det", 9, True),
        ("amelpred-sto", 4, False),
        ("amelpred-sto", 9, True),
        ("spr", 4, False),
        ("ni", 4, False),
        ("none", 9, True),
    ]:
        rep = make_representation(ReprConfig.defaults(kind), 18, action_dim, discrete)
        params = jax.eval_shape(rep.init, jax.random.key(0))
        shapes[kind, discrete] = (
            {k: count(v) for k, v in params.online.items()},
            {k: count(v) for k, v in params.target.items()},
        )
    det_c, det_d = shapes["amelpred-det", False], shapes["amelpred-det", True]
    sto_c, sto_d = shapes["amelpred-sto", False], shapes["amelpred-sto", True]
    assert det_c == (
        {"encoder": 27_264, "transition": 35_424, "projection": 33_312},
        {"encoder": 27_264},
    )
    assert det_d[0]["transition"] == 37_984
    assert sto_c == (
        {"encoder": 28_384, "transition": 35_424, "projection": 2_240},
        {"encoder": 28_384},
    )
    assert sto_d[0]["transition"] == 37_984
    spr_projection = dense_params(32, 512) + dense_params(512, 32)
    assert shapes["spr", False] == (
        {
            "encoder": 27_264,
            "transition": dense_params(36, 512) + dense_params(512, 32),
            "projection": spr_projection,
            "prediction": dense_params(32, 32),
        },
        {"encoder": 27_264, "projection": spr_projection},
    )
    ni_encoder = dense_params(18, 512) + dense_params(512, 512) + dense_params(512, 50)
    ni_model = dense_params(54, 1024) + dense_params(1024, 1024) + dense_params(1024, 50)
    assert shapes["ni", False] == (
        {"encoder": ni_encoder, "transition": ni_model},
        {"encoder": ni_encoder},
    )
    assert shapes["none", True] == ({}, {})
    # The learning-params row of the paper's table: DQN on z (32 -> 64 -> 64 -> 9, and
    # its target) plus encoder, target encoder, transition and projection.
    dqn = 2 * (dense_params(32, 64) + dense_params(64, 64) + dense_params(64, 9))
    assert dqn + sum(det_d[0].values()) + sum(det_d[1].values()) == 139_538
    assert dqn + sum(sto_d[0].values()) + sum(sto_d[1].values()) == 110_706


def test_latent_dims_and_hashable(computed):
    for kind, c in computed.items():
        rep = c["rep"]
        assert rep.latent_dim == (OBS if kind == "none" else 8)
        assert hash(rep) == hash(make_representation(small_config(kind), OBS, ACT, False))
    ni = make_representation(ReprConfig.defaults("ni"), 18, 4, False)
    assert ni.latent_dim == 50


# -------------------------------------------------------------------------- gradients


def test_loss_trains_every_online_module_and_never_the_target(computed):
    for kind, c in computed.items():
        params, g_online, g_target = c["params"], *c["probe"]["loss_grads"]
        assert set(g_target) == set(params.target)
        for name in params.target:
            assert tree_abs_sum(g_target[name]) == 0.0, (kind, name)
        for name in params.online:
            assert tree_abs_sum(g_online[name]) > 0.0, (kind, name)
    assert float(computed["none"]["probe"]["loss"]) == 0.0


def test_critic_features_reach_only_the_online_encoder(computed, batch):
    for kind, c in computed.items():
        g_online, g_target = c["probe"]["z_grads"]
        assert tree_abs_sum(g_target) == 0.0, kind
        if kind == "none":
            np.testing.assert_array_equal(np.asarray(c["probe"]["z"]), np.asarray(batch[0]))
            continue
        assert tree_abs_sum(g_online["encoder"]) > 0.0, kind
        for name in set(g_online) - {"encoder"}:
            assert tree_abs_sum(g_online[name]) == 0.0, (kind, name)


def test_actor_and_target_features_send_no_gradient(computed):
    """Zero gradient w.r.t. online params, target params and the observation."""
    for kind, c in computed.items():
        assert tree_abs_sum(c["probe"]["actor_grads"]) == 0.0, kind
        assert tree_abs_sum(c["probe"]["td_grads"]) == 0.0, kind


def test_feature_sources(computed, batch):
    """At init the target is a copy, so every feature equals encode(online). With a
    different target, AmelPred and SPR give the actor the target encoder's z, Ni the
    online one; TD targets always come from the target encoder."""
    for kind, c in computed.items():
        pr = {k: np.asarray(v) for k, v in c["probe"].items() if isinstance(v, jax.Array)}
        np.testing.assert_allclose(pr["actor"], pr["encode"], atol=1e-6)
        np.testing.assert_allclose(pr["td"], pr["encode"], atol=1e-6)
        if kind == "none":
            np.testing.assert_array_equal(pr["encode"], np.asarray(batch[0]))
            continue
        assert np.abs(pr["encode_other"] - pr["encode"]).max() > 1e-3
        actor_source = pr["encode"] if kind == "ni" else pr["encode_other"]
        np.testing.assert_allclose(pr["actor_other"], actor_source, atol=1e-6)
        np.testing.assert_allclose(pr["td_other"], pr["encode_other"], atol=1e-6)


def test_target_starts_as_a_copy_and_moves_by_sb3_polyak(computed):
    """update_target(online + 1, target, tau) moves each target leaf tau of the way to the
    online value: 99.9 % for AmelPred and SPR (tau 0.999), 0.5 % for Ni (tau 0.005)."""
    for kind, c in computed.items():
        params, new = c["params"], c["probe"]["polyak"]
        tau = 0.005 if kind == "ni" else 0.999
        assert c["rep"].config.tau == tau
        assert set(new) == set(params.target)
        for name in params.target:
            t = [np.asarray(x, np.float64) for x in jax.tree.leaves(params.target[name])]
            o = [np.asarray(x, np.float64) for x in jax.tree.leaves(params.online[name])]
            n = [np.asarray(x, np.float64) for x in jax.tree.leaves(new[name])]
            for t_leaf, o_leaf, n_leaf in zip(t, o, n, strict=True):
                np.testing.assert_array_equal(t_leaf, o_leaf)
                np.testing.assert_allclose(n_leaf, t_leaf + tau * 1.0, rtol=1e-6, atol=1e-6)
    assert set(computed["spr"]["params"].target) == {"encoder", "projection"}
    assert computed["none"]["params"].online == {} == computed["none"]["params"].target


# ------------------------------------------------------------------------ actions, Sto


def test_discrete_actions_enter_one_hot(computed, batch):
    """A discrete representation on int actions equals the continuous one with the same
    parameters on one-hot float actions (|A| = ACT so the fixture's params fit)."""
    obs, _, next_obs = batch
    a = jnp.arange(BATCH) % ACT
    one_hot = np.zeros((BATCH, ACT), np.float32)
    one_hot[np.arange(BATCH), np.asarray(a)] = 1.0
    kinds = ("amelpred-det", "amelpred-sto")
    discrete = {k: make_representation(small_config(k), OBS, ACT, discrete=True) for k in kinds}

    @jax.jit
    def both(params, key):
        out = {}
        for k in kinds:
            on, tg = params[k].online, params[k].target
            out[k] = (
                discrete[k].forward(on, tg, obs, a, next_obs, key)[:2],
                computed[k]["rep"].forward(on, tg, obs, one_hot, next_obs, key)[:2],
            )
        return out

    out = both({k: computed[k]["params"] for k in kinds}, jax.random.key(5))
    for k in kinds:
        (z_d, loss_d), (z_c, loss_c) = out[k]
        np.testing.assert_allclose(np.asarray(z_d), np.asarray(z_c), atol=1e-6)
        assert float(loss_d) == pytest.approx(float(loss_c), rel=1e-5)


def test_sto_sampling(computed):
    """Acting without a key is deterministic and bounded; the forward's z is tanh of the
    same sample that encode draws for that key; other keys give other samples."""
    c = computed["amelpred-sto"]
    pr = {k: np.asarray(v) for k, v in c["probe"].items() if isinstance(v, jax.Array)}
    np.testing.assert_allclose(pr["z"], pr["encode_key"], atol=1e-6)
    assert np.abs(pr["encode_other_key"] - pr["z"]).max() > 1e-2
    assert np.abs(pr["encode"] - pr["z"]).max() > 1e-2
    assert np.all(np.abs(pr["z"]) < 1.0) and np.all(np.abs(pr["encode"]) < 1.0)
    assert float(c["probe"]["metrics"]["repr_sigma"]) > c["rep"].config.min_std
    for kind in ("amelpred-det", "spr", "ni"):  # keys do not matter elsewhere
        pr = computed[kind]["probe"]
        np.testing.assert_array_equal(np.asarray(pr["encode_key"]), np.asarray(pr["encode"]))


def test_bad_inputs_raise_clear_errors(computed, batch):
    obs, action, next_obs = batch
    rep, p = computed["amelpred-det"]["rep"], computed["amelpred-det"]["params"]
    with pytest.raises(ValueError, match="expected"):
        rep.encode(p.online, obs[:, :-1])
    with pytest.raises(ValueError, match="actions have shape"):
        rep.forward(p.online, p.target, obs, action[:, :2], next_obs, None)
    with pytest.raises(ValueError, match="one shape"):
        rep.forward(p.online, p.target, obs, action, next_obs[:4], None)
    sto, ps = computed["amelpred-sto"]["rep"], computed["amelpred-sto"]["params"]
    with pytest.raises(ValueError, match="PRNG key"):
        sto.forward(ps.online, ps.target, obs, action, next_obs, None)
    disc = make_representation(small_config("amelpred-det"), OBS, ACT, discrete=True)
    with pytest.raises(ValueError, match="integers"):
        disc.forward(p.online, p.target, obs, action, next_obs, None)
    with pytest.raises(ConfigError, match="continuous actions"):
        make_representation(small_config("spr"), OBS, 4, discrete=True)
    with pytest.raises(ConfigError, match="unknown representation"):
        make_representation(dataclasses.replace(small_config("none"), kind="byol"), 6, 4, False)
    with pytest.raises(ConfigError, match="obs_dim"):
        make_representation(small_config("ni"), 0, 4, False)
    with pytest.raises(ConfigError, match="tau"):
        make_representation(small_config("ni", tau=0.0), OBS, 4, False)


# ----------------------------------------------------------------------- jit and vmap


def test_jit_and_vmap_over_seeds(computed, batch):
    """jit(vmap(init + forward)) over SEEDS keys: seed 0's slice equals the unbatched
    jitted forward on the same params and key, and seeds differ. The representation is
    also a valid static argument."""
    for kind, c in computed.items():
        params, z, loss, metrics = c["seeds"]
        assert z.shape == (SEEDS, BATCH, c["rep"].latent_dim), kind
        assert loss.shape == (SEEDS,) and metrics["repr_loss"].shape == (SEEDS,)
        np.testing.assert_allclose(np.asarray(z[0]), np.asarray(c["probe"]["z"]), atol=1e-5)
        assert float(loss[0]) == pytest.approx(float(c["probe"]["loss"]), rel=1e-4, abs=1e-6)
        if kind != "none":
            assert np.abs(np.asarray(z[0] - z[1])).max() > 1e-3, kind
            assert float(loss[0]) != float(loss[1]), kind
    c = computed["spr"]
    encode = jax.jit(lambda r, online, o: r.encode(online, o), static_argnums=0)
    z = encode(c["rep"], c["params"].online, batch[0])
    np.testing.assert_allclose(np.asarray(z), np.asarray(c["probe"]["encode"]), atol=1e-6)


# -------------------------------------------------------------------- training signal


def linear_system(n_data=256, seed=0):
    """o' = A o + B a with a stable A: (obs, action, next_obs) arrays."""
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.normal(size=(OBS, OBS)))
    A = 0.9 * q
    B = rng.normal(size=(OBS, ACT)) * 0.5
    obs = rng.normal(size=(n_data, OBS))
    action = rng.uniform(-1, 1, size=(n_data, ACT))
    next_obs = obs @ A.T + action @ B.T
    return tuple(jnp.asarray(x, jnp.float32) for x in (obs, action, next_obs))


def train(rep, params, data, steps, batch_size, lr, key):
    """Adam on the representation loss alone, a Polyak target update after every step;
    (steps,) metrics."""
    opt = optax.adam(lr)

    def update(carry, key):
        online, target, opt_state = carry
        k_idx, k_fwd = jax.random.split(key)
        idx = jax.random.choice(k_idx, data[0].shape[0], (batch_size,), replace=False)
        o, a, o2 = (x[idx] for x in data)

        def loss_fn(online):
            _, loss, metrics = rep.forward(online, target, o, a, o2, k_fwd)
            return loss, metrics

        grads, metrics = jax.grad(loss_fn, has_aux=True)(online)
        updates, opt_state = opt.update(grads, opt_state)
        online = optax.apply_updates(online, updates)
        return (online, rep.update_target(online, target, rep.config.tau), opt_state), metrics

    init = (params.online, params.target, opt.init(params.online))
    return jax.lax.scan(update, init, jax.random.split(key, steps))[1]


@pytest.mark.slow
def test_training_reduces_each_loss(computed):
    """300 Adam steps (lr 1e-3, minibatches of 64 from 256 transitions) on a linear
    system, vmapped over the SEEDS params of the fixture: every seed's loss falls below
    half its initial value, and AmelPredDet's InfoNCE picks the true next state far
    above chance (1/64)."""
    data = linear_system()
    for kind in LEARNED:
        rep, params = computed[kind]["rep"], computed[kind]["seeds"][0]
        run = jax.jit(jax.vmap(lambda p, k, rep=rep: train(rep, p, data, 300, 64, 1e-3, k)))
        metrics = run(params, computed[kind]["keys"])
        losses = np.asarray(metrics["repr_loss"])  # (SEEDS, steps)
        first, last = losses[:, :10].mean(axis=1), losses[:, -10:].mean(axis=1)
        assert np.all(np.isfinite(losses)), kind
        assert np.all(last < 0.5 * first), (kind, first, last)
        if kind == "amelpred-det":
            accuracy = np.asarray(metrics["repr_accuracy"])[:, -10:].mean(axis=1)
            assert np.all(accuracy > 0.2), accuracy
