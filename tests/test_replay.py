"""Replay buffer: exact wrap-around slots, sampling support and uniformity, seed isolation."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxogn import replay


def example():
    """One transition with the train loop's kinds of fields."""
    return dict(
        obs=jnp.zeros(3, jnp.float32),
        action=jnp.zeros((), jnp.int32),
        reward=jnp.zeros((), jnp.float32),
        terminated=jnp.zeros((), bool),
    )


def batch(ids):
    """Transitions whose every field encodes the transition id ``i`` (i = 1, 2, ...)."""
    ids = np.asarray(ids)
    return dict(
        obs=jnp.asarray(np.stack([ids, 10 * ids, 100 * ids], -1), jnp.float32),
        action=jnp.asarray(ids, jnp.int32),
        reward=jnp.asarray(ids / 2, jnp.float32),
        terminated=jnp.asarray(ids % 2 == 1),
    )


add = jax.jit(replay.add)
sample = jax.jit(replay.sample, static_argnums=2)


def test_init_shapes_and_empty_state():
    buf = replay.init(5, example())
    assert buf.capacity == 5
    assert buf.data["obs"].shape == (5, 3) and buf.data["obs"].dtype == jnp.float32
    assert buf.data["action"].shape == (5,) and buf.data["action"].dtype == jnp.int32
    assert buf.data["terminated"].dtype == jnp.bool_
    assert int(buf.position) == 0 and int(buf.size) == 0


@pytest.mark.parametrize("n", [1, 3])
def test_wrap_around_exact_slots(n):
    # capacity 5; add ids 1..12 in chunks of n. Slot s holds the latest id with
    # (id - 1) % 5 == s: ids 11, 12, 8, 9, 10 -> slots 0..4 (hand-computed).
    buf = replay.init(5, example())
    ids = np.arange(1, 13)
    for chunk in np.split(ids, len(ids) // n):
        buf = add(buf, batch(chunk))
    expected = np.array([11, 12, 8, 9, 10])
    np.testing.assert_array_equal(buf.data["action"], expected)
    np.testing.assert_array_equal(buf.data["obs"][:, 2], 100 * expected)
    np.testing.assert_array_equal(buf.data["reward"], expected / 2)
    np.testing.assert_array_equal(buf.data["terminated"], expected % 2 == 1)
    assert int(buf.position) == 12 % 5 and int(buf.size) == 5


def test_partial_fill_tracks_position_and_size():
    buf = add(replay.init(8, example()), batch([1, 2, 3]))
    assert int(buf.position) == 3 and int(buf.size) == 3
    np.testing.assert_array_equal(buf.data["action"], [1, 2, 3, 0, 0, 0, 0, 0])


def test_sample_never_returns_unwritten_slots_and_is_uniform():
    # 3 of 10 slots written: every sample is one of ids 1..3, each about 1/3 of draws.
    buf = add(replay.init(10, example()), batch([1, 2, 3]))
    draws = sample(buf, jax.random.key(0), 30_000)
    ids = np.asarray(draws["action"])
    assert set(np.unique(ids)) == {1, 2, 3}
    # fields of one draw stay together
    np.testing.assert_array_equal(np.asarray(draws["obs"])[:, 1], 10 * ids)
    np.testing.assert_array_equal(np.asarray(draws["terminated"]), ids % 2 == 1)
    counts = np.bincount(ids, minlength=4)[1:]
    expected = len(ids) / 3
    chi2 = np.sum((counts - expected) ** 2 / expected)
    assert chi2 < 13.8  # chi-square, 2 dof, p = 0.001


def test_sample_uniform_over_full_wrapped_buffer():
    # 17 adds into 8 slots: ids 10..17 remain, each drawn with probability 1/8.
    buf = replay.init(8, example())
    for i in range(1, 18):
        buf = add(buf, batch([i]))
    ids = np.asarray(sample(buf, jax.random.key(1), 40_000)["action"])
    assert set(np.unique(ids)) == set(range(10, 18))
    counts = np.bincount(ids - 10, minlength=8)
    expected = len(ids) / 8
    assert np.sum((counts - expected) ** 2 / expected) < 24.3  # 7 dof, p = 0.001


def test_vmap_isolates_seeds():
    # Two seeds: seed 0 gets ids 1.., seed 1 gets ids 101..; capacities shared.
    seeds = 2
    buf = jax.vmap(lambda _: replay.init(4, example()))(jnp.arange(seeds))
    vadd = jax.jit(jax.vmap(replay.add))
    for step in range(3):
        ids = np.array([[1 + 2 * step, 2 + 2 * step], [101 + 2 * step, 102 + 2 * step]])
        buf = vadd(buf, _stack([batch(r) for r in ids]))
    np.testing.assert_array_equal(buf.data["action"], [[5, 6, 3, 4], [105, 106, 103, 104]])
    np.testing.assert_array_equal(buf.size, [4, 4])
    keys = jax.random.split(jax.random.key(2), seeds)
    draws = jax.jit(jax.vmap(replay.sample, in_axes=(0, 0, None)), static_argnums=2)(buf, keys, 500)
    got = np.asarray(draws["action"])
    assert set(np.unique(got[0])) == {3, 4, 5, 6}
    assert set(np.unique(got[1])) == {103, 104, 105, 106}


def test_vmap_seeds_with_different_sizes_sample_their_own_written_slots():
    buf = replay.init(6, example())
    one = add(buf, batch([1]))
    four = add(buf, batch([1, 2, 3, 4]))
    both = jax.tree.map(lambda a, b: jnp.stack([a, b]), one, four)
    keys = jax.random.split(jax.random.key(3), 2)
    got = np.asarray(jax.vmap(replay.sample, in_axes=(0, 0, None))(both, keys, 2_000)["action"])
    assert set(np.unique(got[0])) == {1}
    assert set(np.unique(got[1])) == {1, 2, 3, 4}


def test_same_key_same_sample_different_key_different_sample():
    buf = add(replay.init(16, example()), batch(np.arange(1, 17)))
    a = sample(buf, jax.random.key(4), 64)["action"]
    b = sample(buf, jax.random.key(4), 64)["action"]
    c = sample(buf, jax.random.key(5), 64)["action"]
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_traced_inside_scan():
    # adds and samples inside one jitted scan: 6 adds of one transition into 4 slots.
    def body(buf, i):
        buf = replay.add(buf, {k: v[None] for k, v in _one(i).items()})
        return buf, replay.sample(buf, jax.random.key(0), 1)["action"][0]

    buf, drawn = jax.jit(lambda b: jax.lax.scan(body, b, jnp.arange(1, 7)))(
        replay.init(4, example())
    )
    np.testing.assert_array_equal(buf.data["action"], [5, 6, 3, 4])
    # the draw after add i can only be an id already written (<= i) and still kept
    for i, d in enumerate(np.asarray(drawn), start=1):
        assert max(1, i - 3) <= d <= i


@pytest.mark.parametrize("capacity", [0, -3, 2.5, True])
def test_bad_capacity(capacity):
    with pytest.raises(ValueError, match="capacity"):
        replay.init(capacity, example())


def test_bad_add_inputs():
    buf = replay.init(4, example())
    with pytest.raises(ValueError, match="capacity 4"):
        replay.add(buf, batch(np.arange(1, 6)))
    with pytest.raises(ValueError, match="keys"):
        replay.add(buf, {k: v for k, v in batch([1]).items() if k != "reward"})
    wrong_shape = dict(batch([1, 2]), obs=jnp.zeros((2, 4)))
    with pytest.raises(ValueError, match="'obs'"):
        replay.add(buf, wrong_shape)
    wrong_dtype = dict(batch([1, 2]), action=jnp.zeros(2, jnp.float32))
    with pytest.raises(ValueError, match="'action'"):
        replay.add(buf, wrong_dtype)
    ragged = dict(batch([1, 2]), reward=jnp.zeros(3))
    with pytest.raises(ValueError, match="leading batch axis"):
        replay.add(buf, ragged)


@pytest.mark.parametrize("batch_size", [0, -1, 1.5])
def test_bad_batch_size(batch_size):
    buf = replay.add(replay.init(4, example()), batch([1]))
    with pytest.raises(ValueError, match="batch_size"):
        replay.sample(buf, jax.random.key(0), batch_size)


def test_empty_buffer_sample_rejected():
    with pytest.raises(ValueError, match="empty"):
        replay.sample(replay.init(4, example()), jax.random.key(0), 2)


def _one(i):
    """One unbatched transition with id ``i`` (traced)."""
    return dict(
        obs=jnp.stack([i, 10 * i, 100 * i]).astype(jnp.float32),
        action=jnp.asarray(i, jnp.int32),
        reward=(i / 2).astype(jnp.float32),
        terminated=i % 2 == 1,
    )


def _stack(trees):
    return jax.tree.map(lambda *xs: jnp.stack(xs), *trees)
