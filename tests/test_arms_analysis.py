"""The arms tables (``python -m jaxogn.analysis.arms``) on hand-made records: seed
means, intervals, P(X > Y) and the pairing of two methods' arms."""

import json

import pytest

from jaxogn.analysis import arms


def _run(path, method, sr_by_step, sigma=None):
    """A run directory with one eval record per step (SR per seed) and one chunk."""
    path.mkdir(parents=True)
    (path / "config.json").write_text(json.dumps({"method": f"{method} {path.name}"}))
    losses = {"critic_loss": [0.5, 0.7]}
    if sigma is not None:
        losses |= {"repr_sigma": sigma, "grad_norm_encoder_repr": [4.0, 4.0]}
        losses |= {"grad_norm_encoder_critic": [2.0, 2.0]}
    lines = [{"kind": "chunk", "step": 1000, "losses": losses}]
    for step, sr in sr_by_step.items():
        lines.append({"kind": "eval", "step": step, "sr": sr, "spl": sr, "dts": sr, "cap_sr": sr})
    (path / "metrics.jsonl").write_text("\n".join(json.dumps(x) for x in lines) + "\n")
    return path


def test_arm_table_gives_seed_means_and_the_probability_of_beating_the_base(tmp_path):
    base = _run(tmp_path / "s" / "base", "TD3", {45_000: [0.0, 0.2], 90_000: [0.2, 0.2]})
    arm = _run(
        tmp_path / "s" / "x=1", "TD3", {45_000: [0.4, 0.4], 90_000: [0.6, 0.6]}, [1e-3, 3e-3]
    )
    header, rows = arms.table([arms.read_arm(base), arms.read_arm(arm)], arms.read_arm(base))
    got = dict(zip(header, rows[1], strict=True))
    assert got["arm"] == "s/x=1" and got["seeds"] == "2"
    assert (
        got["SR @ 45 K"] == "0.400"
        and dict(zip(header, rows[0], strict=True))["SR @ 45 K"] == "0.100"
    )
    assert got["SR @ 90 K"] == "0.600 [0.60, 0.60]" and got["SPL @ 90 K"] == "0.600 [0.60, 0.60]"
    assert got["P(SR > base)"] == "1.00 [1.00, 1.00]"  # every arm seed beats every base seed
    assert (
        dict(zip(header, rows[0], strict=True))["P(SR > base)"] == "0.50 [0.50, 0.50]"
    )  # ties count 1/2
    assert got["mean sigma"] == "0.002" and got["critic loss"] == "0.6"
    assert got["encoder grad, repr / critic"] == "2x"


def test_ranking_pairs_the_same_arm_of_two_methods(tmp_path):
    td3 = [
        _run(tmp_path / "td3" / "base", "TD3", {90_000: [0.5, 0.5, 0.5]}),
        _run(tmp_path / "td3" / "r=1", "TD3", {90_000: [0.0, 0.1, 0.2]}),
    ]
    sto = [
        _run(tmp_path / "sto" / "base", "TD3-AmelPredSto", {90_000: [0.1, 0.1, 0.1]}),
        _run(tmp_path / "sto" / "r=1,k=1", "TD3-AmelPredSto", {90_000: [0.1, 0.1, 0.1]}),
    ]
    header, rows = arms.ranking([arms.read_arm(p) for p in td3], [arms.read_arm(p) for p in sto])
    assert header[:3] == ["arm, TD3", "arm, TD3-AmelPredSto", "seeds"]
    first, second = (dict(zip(header, r, strict=True)) for r in rows)
    assert first["SR @ 90 K, TD3"] == "0.500" and first["SR @ 90 K, TD3-AmelPredSto"] == "0.100"
    assert first["TD3-AmelPredSto - TD3 @ 90 K"] == "-0.400 [-0.40, -0.40]"
    assert first["P(TD3-AmelPredSto > TD3)"] == "0.00 [0.00, 0.00]"
    # 0.1 against (0.0, 0.1, 0.2): one win, one tie, one loss per Sto seed -> 1/2
    assert second["arm, TD3-AmelPredSto"] == "sto/r=1,k=1"
    assert second["TD3-AmelPredSto - TD3 @ 90 K"].startswith("+0.000 [")
    assert second["P(TD3-AmelPredSto > TD3)"].startswith("0.50 [")


def test_the_command_line_refuses_unpaired_or_ambiguous_requests(tmp_path, capsys):
    a = _run(tmp_path / "a" / "base", "TD3", {90_000: [0.5]})
    b = _run(tmp_path / "b" / "base", "SAC", {90_000: [0.5]})
    with pytest.raises(SystemExit) as e:
        arms.main([str(a)])  # neither --base nor --against
    assert e.value.code == 2 and "exactly one of --base" in capsys.readouterr().err
    assert arms.main([str(a), str(b), "--against", str(b)]) == 2
    assert "pair the arms one to one: 2 against 1" in capsys.readouterr().err
    assert arms.main([str(a), "--base", str(tmp_path / "missing")]) == 2
    assert "metrics.jsonl" in capsys.readouterr().err
    out = tmp_path / "ranking.md"
    assert arms.main([str(a), "--against", str(b), "--out", str(out)]) == 0
    assert out.read_text().startswith("| arm, TD3 | arm, SAC | seeds |")
