"""What the host loop tells a newcomer: how long a paper-preset run takes on a CPU.

Before compiling, ``table_line`` gives a first estimate from the rates
measured on the 2-core development CPU (``CPU_RATES``); then ``CpuEstimate`` times
the blocks of the run, and the first block after learning starts (the first with
gradient updates, so at the full per-iteration cost) gives this machine's estimate,
once, with a pointer to the quicker presets.
"""

from __future__ import annotations

import time

from jaxogn.config import TrainConfig
from jaxogn.training.trainer import first_update


def format_duration(seconds: float) -> str:
    """'45 s', '12 min', '9.2 h'."""
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


#: Env steps per second of all 5 seeds of the paper preset on the 2-core development
#: CPU (BENCHMARKS.md, "Training throughput", 2026-12-13), by method, else by algorithm.
CPU_RATES = {
    "TD3": 50.0,
    "TD3-AmelPredSto": 64.0,
    "SAC": 70.0,
    "SAC-AmelPredSto": 55.0,
    "td3": 50.0,
    "sac": 55.0,
    "dqn": 3853.0,
}


def table_seconds(config: TrainConfig) -> float:
    """Training seconds of ``config`` at ``CPU_RATES``: the env steps of all its seeds
    at the rate of all 5 (compute-bound on two cores: more seeds, more time)."""
    rate = CPU_RATES.get(config.method, CPU_RATES[config.agent.algo])
    return config.total_steps * config.num_seeds / rate


def estimated(config: TrainConfig, platform: str) -> bool:
    """Whether a run gets the estimates: a paper-preset run on a CPU."""
    return platform == "cpu" and config.preset == "paper"


def table_line(config: TrainConfig, platform: str) -> str | None:
    """The estimate before anything compiles, from ``CPU_RATES`` (None when not
    ``estimated``)."""
    if not estimated(config, platform):
        return None
    return (
        f"the paper preset takes about {format_duration(table_seconds(config))} of "
        "training on the 2-core development CPU (BENCHMARKS.md); this CPU's own estimate "
        "follows after the first block with updates; for a quicker look use "
        "--preset fast, or --preset smoke (seconds)"
    )


class CpuEstimate:
    """Per-block timer of a run on ``platform``; ``block_done`` returns the estimate
    line once (a paper-preset run on a CPU only), else None.

    Args:
        config: the run.  platform: the devices' platform ('cpu', 'gpu', ...).
        block_iterations: env iterations per compiled block.
        iteration: the first iteration of this call (after a resume, past 0).
    """

    def __init__(self, config: TrainConfig, platform: str, block_iterations: int, iteration: int):
        self.config = config
        self.block = block_iterations
        self.iteration = iteration
        self.active = estimated(config, platform)
        self.t_last = time.perf_counter()

    def chunk_started(self) -> None:
        """Restart the timer (the host work between chunks is not a block's time)."""
        self.t_last = time.perf_counter()

    def block_done(self) -> str | None:
        now = time.perf_counter()
        seconds, self.t_last = now - self.t_last, now
        start, self.iteration = self.iteration, self.iteration + self.block
        if not self.active or start < first_update(self.config):
            return None
        self.active = False
        total = self.config.total_steps // self.config.num_envs
        per_iteration = seconds / self.block
        return (
            f"on this CPU the paper preset takes about "
            f"{format_duration(per_iteration * total)} of training "
            f"({format_duration(per_iteration * (total - self.iteration))} left; "
            f"{self.block} iterations took {seconds:.2f} s); for a quicker look use "
            f"--preset fast, or --preset smoke (seconds)"
        )
