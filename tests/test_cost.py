"""The complexity table: the spec's nine rows exactly, and hand-computed MACs."""

import pytest

from jaxogn.analysis import cost
from jaxogn.cli import main as cli
from jaxogn.config import make_config

#: The spec's table (paper, O_TS): method -> (learning params, evaluation params).
SPEC_TABLE = {
    "DQN": (11_922, 5_961),
    "DQN-AmelPredDet": (139_538, 34_121),
    "DQN-AmelPredSto": (110_706, 35_241),
    "SAC": (360_460, 144_649),
    "SAC-AmelPredDet": (501_644, 179_081),
    "SAC-AmelPredSto": (472_812, 180_201),
    "TD3": (777_412, 258_905),
    "TD3-AmelPredDet": (575_884, 178_053),
    "TD3-AmelPredSto": (547_052, 179_173),
}


@pytest.fixture(scope="module")
def table():
    return {row["method"]: row for row in cost.paper_table()}


def test_reproduces_the_spec_table(table):
    for method, (learning, evaluation) in SPEC_TABLE.items():
        assert (table[method]["learning_params"], table[method]["eval_params"]) == (
            learning,
            evaluation,
        ), method


def test_dense_macs_by_hand(table):
    # DQN evaluation: 18*64 + 64*64 + 64*9; learning holds the target network too
    assert table["DQN"]["eval_macs"] == 18 * 64 + 64 * 64 + 64 * 9 == 5_824
    assert table["DQN"]["learning_macs"] == 2 * 5_824
    # vanilla TD3 and SAC (no LayerNorm) equal the paper's Flops column exactly
    assert (table["TD3"]["learning_macs"], table["TD3"]["eval_macs"]) == (773_200, 257_500)
    assert (table["SAC"]["learning_macs"], table["SAC"]["eval_macs"]) == (357_888, 143_616)


def test_tc_observation_widens_the_first_layers():
    ts = cost.complexity(make_config("td3", "none", "paper"))
    tc = cost.complexity(make_config("td3", "none", "paper", observation="tc"))
    # O_TC has 16 inputs instead of 18: 2 fewer rows in the first layer of the actor and
    # of both critics (online and target): (2 x 400) x (2 actors + 4 critics)
    assert ts["learning_params"] - tc["learning_params"] == 2 * 400 * 6


def test_cost_command_prints_the_table(capsys):
    assert cli.main(["cost"]) == 0
    out = capsys.readouterr().out
    assert "| TD3-AmelPredSto | 547 052 |" in out
