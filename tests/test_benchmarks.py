"""The benchmark suite: it completes in --quick mode and writes valid JSON with the
expected keys; the device suite keeps to its file limits and budget; the NumPy policy
export computes the same actions as the JAX agent. No timing assertions."""

from __future__ import annotations

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from benchmarks import __main__ as suite
from benchmarks import (
    env_kernel_probe,
    env_throughput,
    other_envs,
    other_envs_figure,
    peers,
    policy_latency,
    train_throughput,
)
from benchmarks.common import Budget
from benchmarks.env_throughput import add_paper_ratio, predict_seconds
from jaxogn.export import numpy_policy
from jaxogn.task.variants import VehicleDraw

STAGE_FILES = ("env.json", "train.json", "eval.json", "latency.json", "peers.json")
MACHINE_KEYS = {"device", "platform", "jax", "commit", "cpu", "date_utc"}


def _load(folder, name):
    return json.loads((folder / name).read_text())


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    """The plain quick suite, the paper protocol included (about 3 minutes here)."""
    out = tmp_path_factory.mktemp("bench")
    code = suite.main(["--quick", "--paper-protocol", "--protocol-steps", "100", "--out", str(out)])
    return code, out


@pytest.mark.slow
def test_quick_suite_completes_with_valid_json(quick_run):
    code, out = quick_run
    assert code == 0
    files = sorted(p.name for p in out.iterdir())
    assert files == sorted([*STAGE_FILES, "suite.json", "summary.md"])
    log = _load(out, "suite.json")
    assert [s["stage"] for s in log["stages"]] == list(suite.STAGES)
    assert all(s["status"] == "ok" for s in log["stages"])
    for name in STAGE_FILES:
        payload = _load(out, name)
        assert set(payload["machine"]) >= MACHINE_KEYS
        assert {"benchmark", "config", "notes"} <= set(payload)
    summary = (out / "summary.md").read_text()
    assert all(title in summary for title in suite.TITLES.values())


@pytest.mark.slow
def test_quick_rows_count_what_they_claim(quick_run):
    _, out = quick_run
    env = _load(out, "env.json")["results"]
    assert [r["num_envs"] for r in env] == [1, 64]
    for r in env:  # 16 physics steps per control period, 5..7 periods per agent step
        assert r["agent_steps_per_s"] * 16 * 5 <= r["physics_steps_per_s"] * (1 + 1e-6)
        assert r["physics_steps_per_s"] <= r["agent_steps_per_s"] * 16 * 7 * (1 + 1e-6)

    train = _load(out, "train.json")
    methods = {(r["algo"], r["repr"]) for r in train["results"]}
    assert methods == {("td3", "none"), ("td3", "amelpred-sto")}
    for r in train["results"]:
        # learning starts after the warm-up chunk: TD3 updates at every timed iteration
        assert r["updates_per_chunk_per_seed"] == r["iterations"]
        steps = r["seeds"] * r["iterations"]
        assert math.isclose(r["env_steps_per_s"], steps / r["median_s"])
        assert r["compile_s"] > 0 and r["median_s"] > 0
    (cost,) = train["amelpred_cost"]
    assert cost["repr"] == "amelpred-sto"
    assert math.isclose(cost["cost"], cost["vanilla_updates_per_s"] / cost["repr_updates_per_s"])
    (protocol,) = train["protocol"]
    assert protocol["steps"] == 100 and protocol["extrapolated"]
    assert protocol["protocol_s"] > protocol["wall_s"]  # 4 500 x the chunk time of 100 steps
    assert math.isclose(
        protocol["wall_s"], protocol["init_s"] + protocol["chunks_s"] + protocol["evals_s"]
    )

    (evaluation,) = _load(out, "eval.json")["results"]
    assert evaluation["episodes"] == 24 * evaluation["trials"] * evaluation["seeds"]

    latency = _load(out, "latency.json")["results"]
    assert {(r["method"], r["path"]) for r in latency} == {
        (m, p)
        for m in ("TD3-AmelPredSto", "SAC", "DQN")
        for p in ("jax (cpu)", "numpy", "onnxruntime")
    }
    assert all(r["median_us"] <= r["p99_us"] <= r["max_us"] for r in latency)

    peer = _load(out, "peers.json")
    if peer["sb3"]["installed"]:
        (sb3,) = peer["sb3"]["rows"]
        (ratio,) = peer["ratios"]
        assert math.isclose(ratio["ratio"], ratio["jaxogn_steps_per_s"] / sb3["steps_per_s"])
    else:  # recorded, not a failure
        assert "not importable" in peer["sb3"]["reason"] and peer["ratios"] == []
    crazyflow = peer["crazyflow"]
    assert crazyflow["installed"] == ("rows" in crazyflow or "error" in crazyflow)
    if not crazyflow["installed"]:
        assert "not importable" in crazyflow["reason"]


def test_device_suite_with_no_time_skips_everything_within_file_limits(tmp_path):
    code = suite.main(["--device-suite", "--quick", "--budget-s", "0", "--out", str(tmp_path)])
    assert code == 0
    entries = list(tmp_path.iterdir())
    assert len(entries) <= 8 and all(p.is_file() for p in entries)
    train = _load(tmp_path, "train.json")
    assert train["results"] == [] and train["protocol"] == []
    skipped = " ".join(train["notes"])
    assert "train td3:none x 1 seeds: skipped" in skipped
    assert "protocol td3:amelpred-sto x 1 seeds: skipped" in skipped
    for name in ("env.json", "eval.json", "latency.json"):
        payload = _load(tmp_path, name)
        assert payload["results"] == [] and any("skipped" in n for n in payload["notes"])


def test_bad_suite_arguments_exit_with_a_reason(capsys):
    with pytest.raises(SystemExit) as exc:
        suite.main(["--only", "env,gpu"])
    assert exc.value.code == 2
    assert "unknown stage(s) ['gpu']" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        suite.main(["--protocol-steps", "120"])
    assert "multiple of 50" in capsys.readouterr().err


def test_parse_methods():
    assert train_throughput.parse_methods("td3,sac:amelpred-sto") == [
        ("td3", "none"),
        ("sac", "amelpred-sto"),
    ]
    assert len(train_throughput.parse_methods("all")) == 13  # 3 x 5 minus dqn with spr/ni
    assert train_throughput.parse_methods("") == []
    with pytest.raises(ValueError, match="dqn takes no spr/ni"):
        train_throughput.parse_methods("dqn:spr")


def test_budget_records_what_it_turns_away():
    budget = Budget.of(100.0)
    assert budget.allows("small", 1.0)
    assert not budget.allows("big", 1e6)
    assert budget.skipped == ["big: skipped, predicted 1000000 s > 100 s left"]
    assert budget.share(10.0).deadline <= budget.deadline
    assert budget.share(1e6).deadline == budget.deadline
    assert Budget.of(None).allows("anything", 1e12)


def test_fit_protocol_steps_by_hand():
    # 100 iterations in 1 s at 5 seeds: 0.01 s per step; fixed 10 + 2 (compile, init)
    # + 5 + 5 x 1 (eval compile, five evaluations) = 22 s; 222 s for 2 methods
    # -> (111 - 22) / 0.01 = 8 900 steps.
    train = [{"algo": "td3", "repr": "none", "seeds": 5, "iterations": 100, "median_s": 1.0}]
    train[0].update(compile_s=10.0, init_s=2.0)
    evals = [{"algo": "td3", "repr": "none", "seeds": 5, "compile_s": 5.0, "median_s": 1.0}]
    methods = [("td3", "none"), ("td3", "amelpred-sto")]
    fit = suite.fit_protocol_steps
    assert fit(train, evals, methods, 5, 222.0) == (8_900, pytest.approx(111.0))
    # too little time: the fewest steps, predicted 22 + 2 500 x 0.01 s
    assert fit(train, evals, methods, 5, 1.0) == (2_500, pytest.approx(47.0))
    assert fit(train, evals, methods, 5, 1e9) == (450_000, pytest.approx(4_522.0))
    # 10 seeds from the 5-seed rows: per-step and evaluation costs double
    # (111 - (10 + 2 + 5 + 10)) / 0.02 = 4 200
    assert fit(train, evals, methods, 10, 222.0) == (4_200, pytest.approx(111.0))
    assert fit([], evals, methods, 5, 222.0) is None


def test_amelpred_cost_and_peer_ratios_pair_the_right_rows():
    rows = [
        {"algo": "td3", "repr": "none", "seeds": 5, "updates_per_s": 100.0, "hidden": [4]},
        {"algo": "td3", "repr": "amelpred-sto", "seeds": 5, "updates_per_s": 25.0, "hidden": [2]},
        {"algo": "td3", "repr": "amelpred-sto", "seeds": 1, "updates_per_s": 9.0, "hidden": [2]},
    ]
    (cost,) = train_throughput.amelpred_cost(rows)
    assert (cost["seeds"], cost["cost"]) == (5, 4.0)
    jax_rows = [{"algo": "td3", "seeds": s, "env_steps_per_s": 1000.0 * s} for s in (1, 5)]
    sb3 = [{"algo": "td3", "processes": p, "steps_per_s": 10.0 * p} for p in (1, 5)]
    ratios = {(r["seeds"], r["sb3_processes"]): r["ratio"] for r in peers.ratios(jax_rows, sb3)}
    assert ratios == {(1, 1): 100.0, (5, 1): 500.0, (5, 5): 100.0}


NUMPY_METHODS = [
    ("td3", "amelpred-sto"),
    ("td3", "amelpred-det"),
    ("sac", "spr"),
    ("td3", "ni"),
    ("sac", "none"),
    ("dqn", "none"),
]


@pytest.mark.parametrize(("algo", "rep"), NUMPY_METHODS)
def test_numpy_export_computes_the_agents_actions(algo, rep):
    config = train_throughput.bench_config(algo, rep, 1, 8, quick=True)
    agent = train_throughput.trainer_for(config).agent
    state = policy_latency.random_agent_state(agent, seed=3)
    obs = np.random.default_rng(1).uniform(-1, 1, (64, agent.repr.obs_dim)).astype(np.float32)
    expected = np.asarray(agent.act(state, obs, jax.random.PRNGKey(0), 1.0, False))
    got = numpy_policy(agent, state)(obs)
    if algo == "dqn":
        np.testing.assert_array_equal(got, expected)
    else:
        np.testing.assert_allclose(got, expected, atol=2e-5)
        assert np.all(np.abs(got) <= 1.0)


def test_device_protocol_is_skipped_when_even_the_fewest_steps_do_not_fit():
    row = {"algo": "td3", "repr": "amelpred-sto", "seeds": 5, "iterations": 100}
    row.update(median_s=1.0, compile_s=10.0, init_s=2.0)
    done = {"train": {"results": [row], "protocol": [], "notes": [], "config": {}}}
    settings = {"methods": suite.PROTOCOL_METHODS, "seeds": 5, "steps": None}
    train = suite._protocol(settings, Budget.of(30.0), done, False, 200)
    assert train is done["train"] and train["protocol"] == []
    # 2 500 steps x 0.01 s + 12 s = 37 s > 30 s
    assert any(n.startswith("protocol at 2,500 steps: skipped") for n in train["notes"])
    assert train["config"]["protocol_methods"] == []


def test_env_rows_name_their_rollout_and_compare_with_its_paper_row(capsys):
    payload = env_throughput.main(
        ["--sizes", "1", "--steps", "2", "--repeats", "1", "--rollout", "jax,pallas"]
    )
    assert [(r["task"], r["rollout"]) for r in payload["results"]] == [
        ("paper", "jax"),
        ("paper", "pallas"),
    ]
    assert all(r["vs_paper"] == 1.0 for r in payload["results"])
    assert "| paper | analytic | pallas | 1 |" in capsys.readouterr().out
    # a variant is divided by the paper row of its own rollout and size, never another's
    keys = ("task", "rollout", "num_envs", "median_s")
    points = [("paper", "jax", 1, 2.0), ("paper", "pallas", 1, 0.5)]
    points += [("wind", "pallas", 1, 0.6), ("wind", "pallas", 8, 0.7)]
    rows = [{"backend": "analytic", **dict(zip(keys, p, strict=True))} for p in points]
    add_paper_ratio(rows)
    assert [r.get("vs_paper") for r in rows] == [1.0, 1.0, pytest.approx(1.2), None]


@pytest.mark.parametrize(
    "argv,reason",
    [
        (["--rollout", "cuda"], "unknown rollout(s) ['cuda']"),
        (["--rollout", "pallas", "--backend", "mjx"], "--rollout pallas needs --backend analytic"),
    ],
)
def test_bad_env_rollout_exits_2_with_a_reason(argv, reason, capsys):
    with pytest.raises(SystemExit) as exc:
        env_throughput.main(argv)
    assert exc.value.code == 2 and reason in capsys.readouterr().err


def test_bad_probe_task_exits_2_with_the_presets(capsys):
    with pytest.raises(SystemExit) as exc:
        env_kernel_probe.main(["--task", "paper,windy"])
    assert exc.value.code == 2 and "the task presets are paper, wind" in capsys.readouterr().err


def test_probe_hold_action_flies_the_vehicle_it_is_given():
    """The ``hold_action`` loop takes the vehicle as an argument: under the same commands
    a vehicle of twice the mass ends lower than the nominal one (the controller's thrust
    around hover holds about half its weight)."""
    params = env_kernel_probe.EnvParams()
    fn = jax.jit(env_kernel_probe.hold_action_fn(params, 3))
    sim, key = env_kernel_probe.env.initial_sim(params), jax.random.PRNGKey(0)
    v = params.vehicle
    draw = VehicleDraw(jnp.float32(v.mass), jnp.float32(v.thrust_max), v.motor_tau, v.drag)
    nominal = fn(key, sim, draw)
    heavy = fn(key, sim, draw.replace(mass=2 * draw.mass))
    assert float(heavy.body.pos[2]) < float(nominal.body.pos[2]) - 1e-3


def test_env_time_prediction_uses_marginal_cost():
    one = [{"num_envs": 1, "median_s": 0.076}]
    assert predict_seconds(one, 1024) == pytest.approx(0.076 * 1024)
    # a flat launch-bound start: 0.1 s at 1 env, 0.2 s at 1 001 -> 1e-4 s per extra env
    two = [{"num_envs": 1, "median_s": 0.1}, {"num_envs": 1001, "median_s": 0.2}]
    assert predict_seconds(two, 10_001) == pytest.approx(0.2 + 1e-4 * 9_000)
    # noise that makes the bigger call faster never predicts less than the last time
    faster = [{"num_envs": 1, "median_s": 0.3}, {"num_envs": 1001, "median_s": 0.2}]
    assert predict_seconds(faster, 10_001) == pytest.approx(0.2)


@pytest.mark.slow
def test_other_envs_quick_writes_curves_and_wall_time(tmp_path):
    pytest.importorskip("gymnax")
    out = tmp_path / "other.json"
    payload = other_envs.main(["--quick", "--methods", "td3:amelpred-sto", "--out", str(out)])
    assert json.loads(out.read_text())["config"] == payload["config"]
    assert set(payload["machine"]) >= MACHINE_KEYS and payload["random_policy"]["episodes"] == 4
    (row,) = payload["results"]
    assert row["method"] == "TD3-AmelPredSto" and row["wall_s"] > 0 and row["compile_s"] > 0
    curve = row["curve"]
    assert curve["step"] == [200, 400] and np.shape(curve["eval_return"]) == (2, 2)
    assert curve["eval_length"] == [[200.0, 200.0]] * 2
    # the figure script of results/other-envs reads it back: its table's final return is
    # the mean over seeds of the last evaluation, taken here by hand
    other_envs_figure.main([str(tmp_path)])
    final = curve["eval_return"][-1]
    row_md = next(x for x in (tmp_path / "table.md").read_text().splitlines() if "AmelPred" in x)
    assert f"{(final[0] + final[1]) / 2:.1f} +/- {abs(final[0] - final[1]) / 2:.1f}" in row_md
    assert (tmp_path / "curves.png").stat().st_size > 0
