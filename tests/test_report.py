"""jaxogn report over synthetic run directories: every file exists, parses and links."""

import csv
import json
import re

import numpy as np
import pytest
from PIL import Image

from jaxogn.analysis import report
from jaxogn.analysis import runs as report_runs
from jaxogn.analysis import styles as report_styles
from jaxogn.analysis.cost import complexity
from jaxogn.cli import report as report_cli
from jaxogn.config import make_config
from jaxogn.task.params import PAPER_REAL_WORLD_TARGETS, target_grid

SEEDS, TRIALS, T = 2, 2, 5
STEPS = (1000, 2000)
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
TD3_MAX = 8.0


def write_run(path, algo, rep, obs, seed, top=None, cost=False):
    """A run directory in the train loop's layout with synthetic numbers.

    Mean returns per (seed, target) lie in [0, 6); ``top`` puts an exact mean of
    ``top`` at seed 0, target 0, last checkpoint.
    """
    rng = np.random.default_rng(seed)
    cfg = make_config(algo, rep, "smoke", observation=obs, num_seeds=SEEDS)
    (path / "eval").mkdir(parents=True)
    (path / "config.json").write_text(json.dumps({**cfg.to_dict(), "method": cfg.method}))
    targets = target_grid().astype(np.float32)
    start = np.array([0.0, 0.0, 1.0], np.float32)
    lines = []
    for chunk, step in enumerate(STEPS, start=1):
        ret = rng.uniform(0, 6, (SEEDS, 24, TRIALS))
        if top is not None and step == STEPS[-1]:
            ret[0, 0] = top
        success = rng.random((SEEDS, 24, TRIALS)) < 0.5
        frac = np.linspace(0.2, 1.0, T)[:, None]
        positions = start + frac * (targets[:, None, None, None, :] - start)  # (24,1,1,T,3)
        positions = np.broadcast_to(positions[None, :, 0], (SEEDS, 24, TRIALS, T, 3))
        valid = np.arange(T) < rng.integers(3, T + 1, (SEEDS, 24, TRIALS, 1))
        np.savez_compressed(
            path / "eval" / f"step_{step:07d}.npz",
            **{
                "return": ret.astype(np.float32),
                "length": np.full((SEEDS, 24, TRIALS), T, np.int32),
                "success": success,
                "final_distance": rng.uniform(0, 1, (SEEDS, 24, TRIALS)).astype(np.float32),
                "path_length": rng.uniform(1, 3, (SEEDS, 24, TRIALS)).astype(np.float32),
                "cause": np.where(success, 1, 3).astype(np.int32),
                "positions": positions.astype(np.float16),
                "yaw": np.zeros((SEEDS, 24, TRIALS, T), np.float16),
                "valid": valid,
                "targets": targets,
                "start": start,
                "step": np.asarray(step),
            },
        )
        losses = {"critic": rng.random(SEEDS).tolist()}
        lines.append(
            dict(
                kind="chunk",
                chunk=chunk,
                step=step,
                steps_per_s=1e3,
                updates_per_s=1e3,
                losses=losses,
            )
        )
        lines.append(
            dict(
                kind="eval",
                chunk=chunk,
                step=step,
                sr=success.mean(axis=(1, 2)).tolist(),
                spl=rng.uniform(0, 1, SEEDS).tolist(),
                dts=rng.uniform(0, 0.3, SEEDS).tolist(),
                **{"return": ret.mean(axis=(1, 2)).tolist()},
            )
        )
    (path / "metrics.jsonl").write_text("".join(json.dumps(x) + "\n" for x in lines))
    if cost:
        row = dict(
            method=cfg.method,
            learning_params=777412,
            learning_macs=773200,
            eval_params=258905,
            eval_macs=257500,
        )
        (path / "cost.json").write_text(json.dumps(row))
    return path


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    runs = [
        write_run(root / "td3", "td3", "none", "ts", 0, top=TD3_MAX, cost=True),
        write_run(root / "td3_tc", "td3", "none", "tc", 1),
        write_run(root / "td3_sto", "td3", "amelpred-sto", "ts", 2, top=2 * TD3_MAX),
    ]
    out = root / "report"
    md = report.build_report(runs, out, seed=0, reps=50)
    return runs, out, md


def read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


def expected_target_indices():
    grid = target_grid()
    return [int(np.argmin(np.linalg.norm(grid - p, axis=1))) for p in PAPER_REAL_WORLD_TARGETS]


def test_every_figure_is_a_valid_png(built):
    _, out, _ = built
    names = {
        "aggregates",
        "improvement",
        "iqm_vanilla",
        "iqm_amelpredsto",
        "iqm_ts_vs_tc",
        "profile_vanilla",
        "profile_amelpredsto",
        "profile_ts_vs_tc",
        "navigation_vanilla",
        "navigation_amelpredsto",
        "navigation_ts_vs_tc",
    } | {f"trajectories_target{k:02d}" for k in expected_target_indices()}
    found = {p.stem for p in (out / "figures").glob("*.png")}
    assert found == names
    for name in names:
        path = out / "figures" / f"{name}.png"
        assert path.read_bytes()[:8] == PNG_SIGNATURE
        with Image.open(path) as im:
            im.verify()
        with Image.open(path) as im:
            assert im.size[0] > 100 and im.size[1] > 100


def test_report_links_resolve_and_embed_every_figure(built):
    _, out, md = built
    assert md == out / "report.md"
    text = md.read_text()
    links = re.findall(r"\]\(([^)]+)\)", text)
    assert links and all((out / link).is_file() for link in links)
    assert not any(link.startswith("/") for link in links)
    embedded = set(re.findall(r"!\[[^\]]*\]\((figures/[^)]+)\)", text))
    assert embedded == {f"figures/{p.name}" for p in (out / "figures").glob("*.png")}
    assert "divided by 8.000, the maximum of R over TD3 at any checkpoint" in text
    assert "learning params" in text


def test_tables_have_expected_rows_and_columns(built):
    _, out, _ = built
    methods = ["TD3", "TD3/TC", "TD3-AmelPredSto"]
    header, rows = read_csv(out / "tables" / "aggregates.csv")
    assert header == ["method", "metric", "estimate", "ci_low", "ci_high"]
    assert len(rows) == 3 * 4 and {r[0] for r in rows} == set(methods)
    for _, _, point, low, high in rows:
        assert float(low) <= float(point) + 1e-9 and float(point) <= float(high) + 1e-9
    header, rows = read_csv(out / "tables" / "iqm_curves.csv")
    assert len(header) == 5 and len(rows) == 3 * len(STEPS)
    assert sorted({int(r[1]) for r in rows}) == list(STEPS)
    header, rows = read_csv(out / "tables" / "profiles.csv")
    assert len(header) == 5 and len(rows) == 3 * 101
    header, rows = read_csv(out / "tables" / "improvement.csv")
    assert [tuple(r[:2]) for r in rows] == [("TD3", "TD3/TC"), ("TD3-AmelPredSto", "TD3")]
    assert all(0.0 <= float(v) <= 1.0 for r in rows for v in r[2:])
    header, rows = read_csv(out / "tables" / "navigation.csv")
    assert len(header) == 2 + 8 and len(rows) == 3 * len(STEPS)
    header, rows = read_csv(out / "tables" / "causes.csv")
    causes = ["running", "success", "flipped", "outside", "risk", "stalled", "time_limit"]
    assert header == ["method", *causes, "collision"] and len(rows) == 3
    for r in rows:  # synthetic causes: success (1) or outside (3) only
        fractions = [float(v) for v in r[1:]]
        assert sum(fractions) == pytest.approx(1.0)
        assert fractions[1] + fractions[3] == pytest.approx(1.0)
    header, rows = read_csv(out / "tables" / "complexity.csv")
    assert header == ["method", *report_runs.COST_KEYS]
    by_method = {r[0]: r[1:] for r in rows}
    assert by_method.pop("TD3") == ["777412", "773200", "258905", "257500"]  # its cost.json
    configs = {"TD3/TC": ("td3", "none", "tc"), "TD3-AmelPredSto": ("td3", "amelpred-sto", "ts")}
    assert set(by_method) == set(configs)
    for method, (algo, rep, obs) in configs.items():  # no cost.json: counted from config
        cfg = make_config(algo, rep, "smoke", observation=obs, num_seeds=SEEDS)
        assert by_method[method] == [str(v) for k, v in complexity(cfg).items() if k != "method"]


def test_scores_are_returns_over_the_td3_maximum(built):
    runs, out, _ = built
    _, rows = read_csv(out / "tables" / "scores.csv")
    assert len(rows) == 3 * len(STEPS) * SEEDS * 24
    for *_, mean_return, score in rows:
        assert float(score) == pytest.approx(float(mean_return) / TD3_MAX, rel=1e-5)
    top = [r for r in rows if r[0] == "TD3-AmelPredSto" and r[1:4] == [str(STEPS[-1]), "0", "0"]]
    assert float(top[0][5]) == pytest.approx(2.0)
    # the stored mean return is the trial mean of the npz (independent recomputation)
    with np.load(runs[1] / "eval" / f"step_{STEPS[0]:07d}.npz") as f:
        expected = f["return"][1, 5].mean()
    row = [r for r in rows if r[0] == "TD3/TC" and r[1:4] == [str(STEPS[0]), "1", "5"]][0]
    assert float(row[4]) == pytest.approx(expected, rel=1e-5)


def test_metrics_table_is_last_checkpoint_mean_and_std_over_seeds(built):
    runs, out, _ = built
    header, rows = read_csv(out / "tables" / "metrics.csv")
    assert header[:3] == ["method", "step", "SR (%)"] and len(rows) == 3
    lines = [json.loads(x) for x in (runs[0] / "metrics.jsonl").read_text().splitlines()]
    last = [x for x in lines if x["kind"] == "eval"][-1]
    td3 = next(r for r in rows if r[0] == "TD3")
    assert int(td3[1]) == STEPS[-1]
    assert float(td3[2]) == pytest.approx(100 * np.mean(last["sr"]), rel=1e-4)
    assert float(td3[3]) == pytest.approx(100 * np.std(last["sr"]), rel=1e-4, abs=1e-9)
    assert float(td3[6]) == pytest.approx(np.mean(last["dts"]), rel=1e-4)


def test_families_pairs_and_order():
    methods = ["SAC/TC", "TD3-SPR", "TD3", "DQN-AmelPredDet", "SAC", "custom", "TD3-Ni"]
    ordered = list(report_styles.sort_methods({m: m for m in methods}))
    assert ordered == ["DQN-AmelPredDet", "TD3", "TD3-SPR", "TD3-Ni", "SAC", "SAC/TC", "custom"]
    groups = report_styles.families(ordered)
    assert groups == {
        "Vanilla": ["TD3", "SAC"],
        "AmelPredDet": ["DQN-AmelPredDet"],
        "SOTA comparison": ["TD3", "TD3-SPR", "TD3-Ni", "SAC"],
        "TS vs TC": ["TD3", "SAC", "SAC/TC"],
        "Other": ["custom"],
    }
    assert report_styles.default_pairs(ordered) == [("SAC", "SAC/TC")]
    assert report_styles.default_pairs(["DQN", "DQN-AmelPredSto"]) == [("DQN-AmelPredSto", "DQN")]
    assert report_styles.default_pairs(["DQN-AmelPredDet", "DQN", "DQN/TC"]) == [
        ("DQN", "DQN/TC"),
        ("DQN-AmelPredDet", "DQN"),
    ]
    styles = report_styles.method_styles(ordered)
    assert len({s.colour for s in styles.values()}) == len(ordered)
    assert styles["SAC/TC"].linestyle == "--" and styles["SAC"].linestyle == "-"


def test_main_without_td3_falls_back_and_names_pairs(tmp_path, capsys):
    a = write_run(tmp_path / "sac", "sac", "none", "ts", 3)
    b = write_run(tmp_path / "sac_det", "sac", "amelpred-det", "ts", 4)
    out = tmp_path / "out"
    status = report_cli.main(
        [
            str(a),
            str(b),
            "--out",
            str(out),
            "--reps",
            "10",
            "--seed",
            "1",
            "--pair",
            "SAC-AmelPredDet:SAC",
            "--target",
            "0.95,0.95,0.5",
        ]
    )
    assert status == 0
    text = (out / "report.md").read_text()
    assert "the maximum of R over all runs (no TD3 run is present)" in text
    _, rows = read_csv(out / "tables" / "improvement.csv")
    assert [tuple(r[:2]) for r in rows] == [("SAC-AmelPredDet", "SAC")]
    grid = target_grid()
    k = int(np.argmin(np.linalg.norm(grid - [0.95, 0.95, 0.5], axis=1)))
    assert [p.name for p in (out / "figures").glob("trajectories_*.png")] == [
        f"trajectories_target{k:02d}.png"
    ]
    _, rows = read_csv(out / "tables" / "complexity.csv")  # counted from config.json
    assert sorted(r[0] for r in rows) == ["SAC", "SAC-AmelPredDet"]


def test_main_missing_directory_exits_2_with_one_line(tmp_path, capsys):
    status = report_cli.main([str(tmp_path / "nope"), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert status == 2
    assert err.count("\n") == 1 and "does not exist" in err


@pytest.mark.parametrize(
    "argv_tail, message",
    [
        (["--reps", "0"], "reps"),
        (["--trajectory-seed", "2"], "trajectory seed 2"),
        (["--pair", "TD3"], "X:Y"),
        (["--pair", "TD3:SAC"], "'SAC'"),
        (["--method", "DQN"], "'DQN' is not among the runs"),
    ],
)
def test_main_bad_arguments_exit_2(built, tmp_path, capsys, argv_tail, message):
    runs, _, _ = built
    status = report_cli.main(
        [str(runs[0]), "--out", str(tmp_path / "o"), "--reps", "5", *argv_tail]
    )
    err = capsys.readouterr().err
    assert status == 2 and err.count("\n") == 1 and message in err


def test_duplicate_methods_and_broken_files_are_rejected(tmp_path):
    a = write_run(tmp_path / "a", "td3", "none", "ts", 0)
    b = write_run(tmp_path / "b", "td3", "none", "ts", 1)
    with pytest.raises(ValueError, match="both 'TD3'"):
        report.build_report([a, b], tmp_path / "out", reps=5)
    (b / "metrics.jsonl").write_text("{not json\n")
    with pytest.raises(ValueError, match="metrics.jsonl:1"):
        report_runs.load_run(b)
    (a / "eval" / f"step_{STEPS[0]:07d}.npz").write_bytes(b"garbage")
    with pytest.raises(ValueError, match="readable"):
        report_runs.load_run(a)


def test_training_diagnostics_are_plotted_with_their_seed_means(tmp_path):
    run = write_run(tmp_path / "sto", "td3", "amelpred-sto", "ts", 3)
    lines = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    sigma = {1000: [0.5, 0.3], 2000: [0.02, 0.04]}
    for line in lines:
        if line["kind"] == "chunk":
            line["losses"].update(repr_sigma=sigma[line["step"]], repr_kl=[18.0, 20.0])
    (run / "metrics.jsonl").write_text("".join(json.dumps(x) + "\n" for x in lines))
    out = tmp_path / "report"
    md = report.build_report([run], out, seed=0, reps=20, normaliser="TD3-AmelPredSto")
    text = md.read_text()
    assert "## Training diagnostics" in text
    for name in ("repr_sigma", "repr_kl"):
        assert (out / "figures" / f"diagnostic_{name}.png").read_bytes()[:8] == PNG_SIGNATURE
    with open(out / "tables" / "diagnostics.csv") as f:
        rows = {(r["name"], int(r["step"])): float(r["mean"]) for r in csv.DictReader(f)}
    assert rows[("repr_sigma", 1000)] == pytest.approx(0.4)
    assert rows[("repr_sigma", 2000)] == pytest.approx(0.03)
    assert rows[("repr_kl", 2000)] == pytest.approx(19.0)
    assert ("grad_norm_encoder_repr", 1000) not in rows  # not logged, not plotted


@pytest.mark.parametrize("reference", ["TD3", "DQN"])
@pytest.mark.parametrize("shift", [0.0, -10.0])
def test_score_definition_says_what_normalise_did(reference, shift):
    """The report's sentence gives the numbers that turn mean returns into scores."""
    from jaxogn.analysis import stats
    from jaxogn.analysis.sections import score_definition

    rng = np.random.default_rng(0)
    returns = {"TD3": rng.uniform(0, 6, (3, 24)) + shift, "SAC": rng.uniform(0, 6, (3, 24)) + shift}
    norm = stats.normalise(returns, reference)
    text = score_definition(norm, reference)
    numbers = [float(x) for x in re.findall(r"-?\d+\.\d{3}", text)]
    if shift == 0.0:
        assert "divided by" in text and "min-max" not in text
        top = numbers[0]
        expected = {m: r / top for m, r in returns.items()}
    else:
        assert "min-max scaled" in text and "divided by" not in text.split(":")[1]
        low, top = numbers[0], numbers[1]
        expected = {m: (r - low) / (top - low) for m, r in returns.items()}
        assert low == pytest.approx(min(r.min() for r in returns.values()), abs=1e-3)
    pool = [returns[reference]] if reference in returns else list(returns.values())
    assert top == pytest.approx(max(r.max() for r in pool), abs=1e-3)
    assert ("all runs (no" in text) == (reference not in returns)
    for m in returns:
        np.testing.assert_allclose(norm.scores[m], expected[m], atol=1e-3)
