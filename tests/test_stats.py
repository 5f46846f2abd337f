"""Statistics wrappers against hand-computed values and rliable's own reference functions."""

import numpy as np
import pytest
from rliable import library as rly
from rliable import metrics

from jaxogn.analysis import stats

REPS = 200

# 2 runs x 4 tasks. Sorted: .1 .2 .3 .4 .5 .6 .7 10; the middle 50 % is .3 .4 .5 .6.
KNOWN = np.array([[0.1, 0.2, 0.3, 0.4], [0.5, 0.6, 0.7, 10.0]])


def random_scores(seed, runs=5, tasks=24, *extra):
    return np.random.default_rng(seed).uniform(0, 1.2, (runs, tasks, *extra))


def test_aggregates_of_a_known_array():
    est = stats.aggregates({"A": KNOWN}, reps=REPS)["A"]
    iqm, mean, median, gap = est.point
    assert iqm == pytest.approx(0.45)  # (.3 + .4 + .5 + .6) / 4
    assert mean == pytest.approx(12.8 / 8)
    assert median == pytest.approx(0.45)  # task means .3 .4 .5 5.2 -> (.4 + .5) / 2
    assert gap == pytest.approx(1 - (2.8 + 1.0) / 8)  # scores clipped at 1
    assert stats.AGGREGATE_NAMES == ("IQM", "Mean", "Median", "Optimality gap")


def test_iqm_of_one_to_eight():
    scores = np.arange(1.0, 9.0).reshape(2, 4)
    assert stats.aggregates({"A": scores}, reps=REPS)["A"].point[0] == pytest.approx(4.5)


def test_confidence_intervals_contain_the_point_and_are_reproducible():
    scores = {"A": random_scores(0), "B": random_scores(1) + 0.3}
    first = stats.aggregates(scores, seed=3, reps=REPS)
    again = stats.aggregates(scores, seed=3, reps=REPS)
    other = stats.aggregates(scores, seed=4, reps=REPS)
    for m in scores:
        e = first[m]
        assert e.point.shape == e.low.shape == e.high.shape == (4,)
        assert np.all(e.low <= e.point) and np.all(e.point <= e.high)
        assert np.all(e.low < e.high)
        np.testing.assert_array_equal(e.low, again[m].low)
        np.testing.assert_array_equal(e.high, again[m].high)
        assert not np.array_equal(e.low, other[m].low)
        np.testing.assert_array_equal(e.point, other[m].point)


def test_a_method_estimate_does_not_depend_on_the_other_methods():
    a = random_scores(0)
    alone = stats.aggregates({"A": a}, seed=1, reps=REPS)["A"]
    with_b = stats.aggregates({"B": random_scores(1), "A": a}, seed=1, reps=REPS)["A"]
    np.testing.assert_array_equal(alone.low, with_b.low)


def test_global_numpy_rng_is_left_as_it_was():
    np.random.seed(123)  # noqa: NPY002 - the global RNG is what is under test
    expected = np.random.rand(3)  # noqa: NPY002
    np.random.seed(123)  # noqa: NPY002
    stats.aggregates({"A": random_scores(0)}, seed=9, reps=20)
    np.testing.assert_array_equal(np.random.rand(3), expected)  # noqa: NPY002


def test_bootstrap_ci_matches_rliable_seeded_the_same_way():
    # Seeding numpy's global RNG as documented and calling rliable directly gives the
    # same interval: the wrapper adds no statistics of its own.
    s = random_scores(5)
    est = stats.aggregates({"A": s}, seed=2, reps=REPS)["A"]
    np.random.seed(stats.method_seed(2, "A"))  # noqa: NPY002 - rliable's global RNG
    _, ci = rly.get_interval_estimates(
        {"A": s}, lambda x: np.array([metrics.aggregate_iqm(x)]), reps=REPS
    )
    np.testing.assert_allclose([est.low[0], est.high[0]], ci["A"][:, 0])


def test_iqm_curves_per_checkpoint():
    # checkpoint c holds KNOWN + c: IQM shifts by c exactly.
    curve = np.stack([KNOWN + c for c in range(3)], axis=-1)
    est = stats.iqm_curves({"A": curve}, reps=REPS)["A"]
    np.testing.assert_allclose(est.point, [0.45, 1.45, 2.45])
    assert est.low.shape == (3,)
    assert np.all(est.low <= est.point + 1e-12) and np.all(est.point <= est.high + 1e-12)


def test_performance_profile_points():
    scores = np.array([[0.1, 0.5], [0.9, 0.3]])
    est = stats.performance_profiles({"A": scores}, [-1.0, 0.2, 0.4, 0.5, 1.0], reps=REPS)["A"]
    # strictly above tau: 4/4, 3/4 (.5 .9 .3), 2/4 (.5 .9), 1/4 (.9; .5 is not > .5), 0
    np.testing.assert_allclose(est.point, [1.0, 0.75, 0.5, 0.25, 0.0])
    assert est.low[0] == est.high[0] == 1.0 and est.low[-1] == est.high[-1] == 0.0


def test_performance_profile_matches_rliable_default_profile():
    s = random_scores(7)
    taus = np.linspace(0, 1.2, 13)
    ours = stats.performance_profiles({"A": s}, taus, reps=10)["A"].point
    theirs = rly.score_distributions(s, taus)
    np.testing.assert_allclose(ours, theirs)


def test_probability_of_improvement_disjoint_and_identical():
    low = np.random.default_rng(0).uniform(0, 1, (5, 24))
    high = low + 2.0
    est = stats.probability_of_improvement(
        {"hi": high, "lo": low}, [("hi", "lo"), ("lo", "hi"), ("lo", "lo")], reps=REPS
    )
    assert float(est[("hi", "lo")].point) == 1.0
    assert est[("hi", "lo")].low == est[("hi", "lo")].high == 1.0
    assert float(est[("lo", "hi")].point) == 0.0
    assert float(est[("lo", "lo")].point) == 0.5


def test_probability_of_improvement_hand_computed_with_ties():
    # one task; x = (1, 2), y = (2, 0, 3): pairs (x > y) = 1>0, 2>0 -> 2; ties 2=2 -> 1/2.
    x = np.array([[1.0], [2.0]])
    y = np.array([[2.0], [0.0], [3.0]])
    assert stats.improvement_probability(x, y) == pytest.approx(2.5 / 6)


def test_improvement_probability_equals_rliable_mann_whitney():
    rng = np.random.default_rng(11)
    x = rng.integers(0, 4, (5, 24)).astype(float)  # many ties
    y = rng.integers(0, 4, (3, 24)).astype(float)
    assert stats.improvement_probability(x, y) == pytest.approx(
        metrics.probability_of_improvement(x, y)
    )


def test_probability_of_improvement_ci_is_reproducible_and_contains_point():
    scores = {"A": random_scores(0), "B": random_scores(1) + 0.1}
    one = stats.probability_of_improvement(scores, [("B", "A")], seed=0, reps=REPS)[("B", "A")]
    two = stats.probability_of_improvement(scores, [("B", "A")], seed=0, reps=REPS)[("B", "A")]
    three = stats.probability_of_improvement(scores, [("B", "A")], seed=1, reps=REPS)[("B", "A")]
    assert one.low <= one.point <= one.high and one.low < one.high
    assert (one.low, one.high) == (two.low, two.high)
    assert (one.low, one.high) != (three.low, three.high)


def test_normalise_by_reference_maximum():
    returns = {"TD3": np.array([[2.0, 4.0], [1.0, -1.0]]), "SAC": np.array([[8.0, 0.0]])}
    norm = stats.normalise(returns)
    assert norm.normaliser == 4.0 and norm.reference == "TD3"
    np.testing.assert_allclose(norm.scores["SAC"], [[2.0, 0.0]])
    np.testing.assert_allclose(norm.scores["TD3"], [[0.5, 1.0], [0.25, -0.25]])
    by_sac = stats.normalise(returns, reference="SAC")
    assert by_sac.normaliser == 8.0 and by_sac.reference == "SAC"


def test_normalise_min_max_when_the_reference_maximum_is_not_positive():
    returns = {"TD3": np.array([[-4.0, -2.0]]), "SAC": np.array([[-10.0, -1.0]])}
    norm = stats.normalise(returns)
    assert (norm.normaliser, norm.offset) == (-2.0, -10.0)
    np.testing.assert_allclose(norm.scores["TD3"], [[6.0 / 8.0, 1.0]])
    np.testing.assert_allclose(norm.scores["SAC"], [[0.0, 9.0 / 8.0]])


def test_normalise_falls_back_to_all_methods():
    norm = stats.normalise({"SAC": np.array([[3.0, 6.0]]), "DQN": np.array([[1.0, 2.0]])})
    assert norm.reference is None and norm.normaliser == 6.0
    np.testing.assert_allclose(norm.scores["DQN"], [[1 / 6, 2 / 6]])


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: stats.aggregates({}), "non-empty dict"),
        (lambda: stats.aggregates({"A": np.ones(3)}), "2-D"),
        (lambda: stats.aggregates({"A": np.array([[np.nan, 1.0]])}), "finite"),
        (lambda: stats.aggregates({"A": KNOWN}, reps=0), "reps"),
        (lambda: stats.aggregates({"A": KNOWN}, seed=-1, reps=5), "seed"),
        (lambda: stats.iqm_curves({"A": KNOWN}), "3-D"),
        (lambda: stats.performance_profiles({"A": KNOWN}, []), "taus"),
        (lambda: stats.probability_of_improvement({"A": KNOWN}, [("A", "B")]), "'B'"),
        (lambda: stats.normalise({"A": -np.ones((2, 2))}, "A"), "cannot normalise"),
    ],
)
def test_bad_input_raises_value_error(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_mean_interval_hand_computed_and_normal_width():
    # two points: the resampled mean is 0, 1/2 or 1 with P = 1/4, 1/2, 1/4, so the
    # 2.5 % and 97.5 % points are the extremes; a constant sample has no spread
    assert stats.mean_interval(np.array([0.0, 1.0]), reps=4000) == (0.0, 1.0)
    assert stats.mean_interval(np.full(5, 0.3)) == pytest.approx((0.3, 0.3))
    # n = 1000 draws of {0, 1}: mean 0.5, sd 0.5, so 0.5 +/- 1.96 * 0.5 / sqrt(1000)
    low, high = stats.mean_interval(np.resize([0.0, 1.0], 1000), reps=20000, seed=3)
    half = 1.96 * 0.5 / np.sqrt(1000)
    assert low == pytest.approx(0.5 - half, abs=0.004)
    assert high == pytest.approx(0.5 + half, abs=0.004)
    x = np.array([0.1, 0.4, 0.9])
    assert stats.mean_interval(x, seed=1) == stats.mean_interval(x, seed=1)
    assert stats.mean_interval(x, confidence=0.5)[1] < stats.mean_interval(x)[1]


@pytest.mark.parametrize(
    "x, kwargs",
    [
        ([], {}),
        ([[0.1, 0.2]], {}),
        ([0.1, np.nan], {}),
        ([0.1], {"reps": 0}),
        ([0.1], {"confidence": 1.0}),
    ],
)
def test_mean_interval_refuses_bad_input(x, kwargs):
    with pytest.raises(ValueError, match="x must|reps|confidence"):
        stats.mean_interval(np.asarray(x, float), **kwargs)
