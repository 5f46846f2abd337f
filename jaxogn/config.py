"""The one config system: frozen dataclasses for agents, representations and runs.

``make_config(algo, repr, preset, **overrides)`` resolves the defaults of the spec
(SB3's defaults per algorithm, the paper's AmelPred settings, the run presets) and
validates the result; ``TrainConfig.to_dict`` / ``from_dict`` round-trip through
``config.json``.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass, field
from functools import cached_property

from jaxogn import protocol as protocols
from jaxogn.kinds import ALGORITHMS, REPRESENTATIONS
from jaxogn.methods import OBSERVATIONS, Method, algorithms, continuous_only, representations

PRESETS = ("paper", "fast", "smoke")
#: Minutes of training after which the host loop saves a checkpoint, inside a chunk
#: too (``jaxogn train --checkpoint-minutes``, ``jaxogn.experiment.midchunk``).
CHECKPOINT_MINUTES = 10.0
#: Physics backends of the env (``jaxogn.env`` validates ``EnvParams.backend`` with it).
BACKENDS = ("analytic", "mjx")
#: Env families of ``TrainConfig.env``: the OGN task ('ogn'), 'gymnax:<id>' and
#: 'brax:<name>[@<backend>]' (``jaxogn.training.environments`` builds them), and
#: 'custom:<name>', a protocol env object passed to ``make_train(config, env=...)``.
ENV_FAMILIES = ("ogn", "gymnax", "brax", "custom")
#: What each preset is, for ``--help`` and the README.
PRESET_HELP = {
    "paper": "the paper's protocol: 1 env per seed, 450 000 steps in 50 chunks, SB3 defaults",
    "fast": "throughput: 8 envs per seed, 2 gradient steps per iteration, batch 512",
    "smoke": "a tiny run that finishes in seconds on a CPU (2 seeds, 2 000 steps, small nets)",
}

#: ``--task`` presets: name -> ``TrainConfig.task`` (``TaskParams`` overrides); each
#: variant preset turns one ``jaxogn.task.variants`` field on at its defaults.
TASK_PRESETS = {
    "paper": {},
    "wind": {"wind": {}},
    "moving-target": {"target_motion": {}},
    "obstacles": {"obstacles": {}},
    "randomised": {"randomisation": {}},
}
#: What each task preset is, for ``--help`` and the README.
TASK_HELP = {
    "paper": "the paper's task",
    "wind": "constant wind 0.2-0.5 m/s from a random direction plus 0.1 m/s gusts (tau 1 s)",
    "moving-target": "the target moves at 0.05-0.15 m/s, bouncing inside the target grid",
    "obstacles": "3 cylinders (radius 0.05-0.15 m): a collision fails; +5 ranger inputs",
    "randomised": "mass and thrust x0.9-1.1, motor tau x0.75-1.5, drag x0.5-1.5, "
    "observation noise std 0-0.02, action latency 0-2 control periods",
}


#: Per-run hyperparameters every run has: name -> (config section, field); section
#: 'task' is a ``TaskParams`` field (``TrainConfig.task``, OGN only). ``lr`` is the
#: actor's, critic's and SAC temperature's Adam rate, ``repr_lr`` the representation's;
#: ``tau`` the actor/critic target rate, ``repr_tau`` the target encoder's;
#: ``repr_coef`` the representation loss weight; ``gamma`` the discount. The switches (1
#: or 0, ``BOOLEAN_HPARAMS``): ``repr_critic_grad`` whether the critic's gradient
#: reaches the encoder, ``repr_target_delayed`` whether the target encoder moves with
#: the actor step, ``authors_init`` the authors' initialisation, and the task's
#: ``success_truncates``, ``authors_reward``, ``authors_success``,
#: ``still_consecutive`` and ``normalise_obs`` (``jaxogn.protocol``). Each
#: representation kind adds the ``ReprConfig`` fields it reads per run
#: (``jaxogn.kinds.ReprSpec.hparams``, e.g. AmelPredSto's ``repr_min_std``,
#: ``repr_target_sample``, ``repr_separate_samples``) after ``gamma``. They are leaves
#: of each run's ``AgentState.hparams`` (not program constants), so a sweep shares one
#: program.
_SHARED_HPARAMS = (
    ("lr", ("agent", "lr")),
    ("repr_lr", ("repr", "lr")),
    ("tau", ("agent", "tau")),
    ("repr_tau", ("repr", "tau")),
    ("repr_coef", ("repr", "coef")),
    ("gamma", ("agent", "gamma")),
)
_SHARED_SWITCHES = (
    ("repr_critic_grad", ("repr", "critic_grad")),
    ("repr_target_delayed", ("repr", "target_delayed")),
    ("authors_init", ("agent", "authors_init")),
)
#: The task's switches (``TaskParams`` fields, all booleans).
TASK_SWITCHES = (
    "success_truncates",
    "authors_reward",
    "authors_success",
    "still_consecutive",
    "normalise_obs",
)


def hparam_table() -> dict[str, tuple[str, str]]:
    """Every per-run hyperparameter: name -> (config section, field), the shared ones
    and those of the registered representation kinds (``jaxogn.kinds``)."""
    kinds = dict.fromkeys(f for spec in REPRESENTATIONS.values() for f in spec.hparams)
    return dict(
        [
            *_SHARED_HPARAMS,
            *((f"repr_{f}", ("repr", f)) for f in kinds),
            *_SHARED_SWITCHES,
            *((name, ("task", name)) for name in TASK_SWITCHES),
        ]
    )


def boolean_hparams() -> tuple[str, ...]:
    """The hyperparameters that are switches (1 or 0): the bool fields of the table."""
    defaults = {"agent": AgentConfig(), "repr": ReprConfig()}
    return tuple(
        name
        for name, (section, f) in hparam_table().items()
        if section == "task" or isinstance(getattr(defaults[section], f), bool)
    )


#: The module's tables, computed from the registry when asked for (``HPARAMS``:
#: ``hparam_table()``, ``BOOLEAN_HPARAMS``, and ``jaxogn.methods``' ``ALGOS``,
#: ``REPRS``, ``CONTINUOUS_ONLY_REPRS``).
_TABLES = {
    "HPARAMS": hparam_table,
    "BOOLEAN_HPARAMS": boolean_hparams,
    "ALGOS": algorithms,
    "REPRS": representations,
    "CONTINUOUS_ONLY_REPRS": continuous_only,
}


def __getattr__(name: str):
    if name in _TABLES:
        return _TABLES[name]()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class ConfigError(ValueError):
    """An invalid configuration, with a one-line reason."""


@dataclass(frozen=True)
class ReprConfig:
    """State representation learning settings.

    Attributes:
        kind: 'none', 'amelpred-det', 'amelpred-sto', 'spr' or 'ni'.
        latent_dim: size of z.  hidden_dim: encoder/transition/projection width.
        model_hidden_dim: width of TD3-Ni's latent model.
        lr: Adam learning rate of encoder, transition and projection.
        tau: target-encoder Polyak rate, SB3 convention
            ``target <- (1 - tau) * target + tau * online``.
        coef: weight of the representation loss in the joint loss.
        temperature: InfoNCE temperature (AmelPredDet).
        min_std: added to ``softplus`` for the stochastic heads.
        target_sample: AmelPredSto's TD targets and actor inputs from the target
            encoder use tanh(a reparameterised sample), sb3-srl's ``target_forward_z``
            default (the paper's preset); False uses tanh(mu).
        critic_grad: the critic's gradient reaches the encoder (the paper's joint
            optimisation); False stops it at the encoder's output (sb3-srl's TD3 before
            2025-07-16, whose critic saw a ``dist.sample()``), so the representation
            loss alone trains the encoder.
        target_delayed: the target encoder moves with the actor step (TD3: every
            ``policy_delay`` updates, the authors' code) instead of after every update.
        separate_samples: AmelPredSto's critic input and its loss's transition input
            are two samples of the encoder (the authors' code) instead of one.
    """

    kind: str = "none"
    latent_dim: int = 32
    hidden_dim: int = 512
    model_hidden_dim: int = 1024
    lr: float = 1e-3
    tau: float = 0.999
    coef: float = 1.0
    temperature: float = 0.1
    min_std: float = 1e-5
    target_sample: bool = True
    critic_grad: bool = True
    target_delayed: bool = False
    separate_samples: bool = False

    @staticmethod
    def defaults(kind: str) -> ReprConfig:
        """The defaults of ``kind``: the class's, overridden by its declaration's
        (``jaxogn.kinds.ReprSpec.defaults``; TD3-Ni differs from the AmelPred family)."""
        spec = REPRESENTATIONS.get(kind)
        return ReprConfig(kind=kind, **(spec.defaults if spec else {}))


@dataclass(frozen=True)
class AgentConfig:
    """Off-policy agent settings (SB3 defaults per algorithm, see ``defaults``).

    Attributes:
        algo: 'dqn', 'td3' or 'sac'.
        hidden: actor and critic (Q-network) hidden widths.
        lr: Adam learning rate of actor and critic.
        batch_size, gamma: as usual.
        tau: actor/critic target Polyak rate (SB3 convention); 1.0 = hard copy.
        train_freq: env iterations between updates.  gradient_steps: updates each time.
        target_update_interval: iterations between target updates (DQN: 10 000).
        policy_delay: TD3 actor/target update period, in updates.
        exploration_noise, target_noise, target_noise_clip: TD3 Gaussian noises.
        max_grad_norm: global-norm gradient clip of the critic (DQN: 10), or None.
        eps_start, eps_end, eps_fraction: DQN epsilon-greedy schedule (fraction of
            the total steps).
        log_std_min, log_std_max, init_alpha, target_entropy: SAC (target entropy
            None = -dim(A)).
        authors_init: initialise as the authors' code (``jaxogn.nn.authors_init``):
            PyTorch's default for actor and critic layers, orthogonal gain 1 and zero
            biases for the representation's; False: orthogonal gain sqrt 2 (hidden) and
            1 (outputs), zero biases.
    """

    algo: str = "td3"
    hidden: tuple[int, ...] = (400, 300)
    lr: float = 1e-3
    batch_size: int = 256
    gamma: float = 0.99
    tau: float = 0.005
    train_freq: int = 1
    gradient_steps: int = 1
    target_update_interval: int = 1
    policy_delay: int = 2
    exploration_noise: float = 0.1
    target_noise: float = 0.2
    target_noise_clip: float = 0.5
    max_grad_norm: float | None = None
    eps_start: float = 1.0
    eps_end: float = 0.05
    eps_fraction: float = 0.1
    log_std_min: float = -20.0
    log_std_max: float = 2.0
    init_alpha: float = 1.0
    target_entropy: float | None = None
    authors_init: bool = False

    @staticmethod
    def defaults(algo: str, with_repr: bool = False) -> AgentConfig:
        """The algorithm's declared defaults (``jaxogn.kinds.AlgoSpec``: SB3's, and
        TD3's [256, 256] reduction on z)."""
        _choice("algorithm", algo, algorithms())
        spec = ALGORITHMS[algo]
        return AgentConfig(algo=algo, **{**spec.defaults, **(spec.with_repr if with_repr else {})})


@dataclass(frozen=True)
class TrainConfig:
    """One run: an agent, a representation, the env variant and the protocol.

    Attributes:
        agent, repr: sub-configs.
        env: 'ogn' (the paper's task), or another protocol env: 'gymnax:<id>' (e.g.
            'gymnax:Pendulum-v1'), 'brax:<name>[@<backend>]' (e.g.
            'brax:inverted_pendulum'), 'custom:<name>' (an env object given to
            ``make_train``); see ``jaxogn.training.environments``.
        observation: 'ts' (target sensors) or 'tc' (target coordinates) (OGN only).
        backend: physics backend, 'analytic' or 'mjx' (OGN only).
        task: overrides of ``jaxogn.task.params.TaskParams`` fields (e.g. ``targets`` as a list
            of (x, y, z) m, ``episode_time``, a variant such as ``{"wind": {}}``, see
            ``TASK_PRESETS``); empty = the paper's task (OGN only).
        num_seeds: seeds trained in parallel (a vmap axis).  seed: base seed.
        total_steps: env transitions per seed.  chunk_steps: transitions per chunk.
        num_envs: parallel envs per seed.  learning_starts: random-action transitions.
        buffer_capacity: replay transitions per seed.
        eval_chunks: chunks (1-based) after which to evaluate.
        eval_trials: evaluation episodes per target and seed (OGN), per seed (other envs).
        eval_max_steps: agent steps an OGN evaluation episode may take (the authors'
            cap; an episode still running then counts as not reached); None = the
            whole episode time.
        sample_before_add: the update of iteration t samples the replay buffer as it
            was before iteration t's transitions were stored, so that it does not wait
            for that iteration's env step (the newest transitions become sampleable one
            iteration later); False (default): SB3's order, store then sample.
        preset: the preset this config came from (for the record).
        protocol: the protocol this config came from (``jaxogn.protocol``: 'paper',
            'authors' or 'authors:FIELD,...'; for the record).
    """

    agent: AgentConfig = field(default_factory=AgentConfig)
    repr: ReprConfig = field(default_factory=ReprConfig)
    env: str = "ogn"
    observation: str = "ts"
    backend: str = "analytic"
    task: dict = field(default_factory=dict)
    num_seeds: int = 5
    seed: int = 0
    total_steps: int = 450_000
    chunk_steps: int = 9_000
    num_envs: int = 1
    learning_starts: int = 2_048
    buffer_capacity: int = 65_536
    eval_chunks: tuple[int, ...] = (5, 10, 20, 35, 50)
    eval_trials: int = 10
    eval_max_steps: int | None = None
    sample_before_add: bool = False
    preset: str = "paper"
    protocol: str = "paper"

    @property
    def num_chunks(self) -> int:
        return self.total_steps // self.chunk_steps

    @property
    def iterations_per_chunk(self) -> int:
        """Vectorised env steps (each of ``num_envs`` transitions) per chunk."""
        return self.chunk_steps // self.num_envs

    @cached_property
    def task_params(self):
        """The ``TaskParams`` of ``task``, built once per config (``validate`` checks
        it, ``jaxogn.training.environments.env_params`` uses it); ``TypeError`` or
        ``ValueError`` for bad overrides."""
        from jaxogn.task.params import make_task

        return make_task(self.task)

    @property
    def method_id(self) -> Method:
        """The ``Method`` of this run (algorithm, representation, observation)."""
        return Method(self.agent.algo, self.repr.kind, self.observation)

    @property
    def method(self) -> str:
        """Display name, e.g. 'TD3-AmelPredSto' or 'SAC/TC'."""
        return self.method_id.name

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @staticmethod
    def from_dict(d: dict) -> TrainConfig:
        """Inverse of ``to_dict`` (lists back to tuples)."""
        d = dict(d)
        agent = d.pop("agent")
        agent = AgentConfig(**{**agent, "hidden": tuple(agent["hidden"])})
        rep = ReprConfig(**d.pop("repr"))
        d["eval_chunks"] = tuple(d["eval_chunks"])
        return TrainConfig(agent=agent, repr=rep, **d)


def _preset_fields(preset: str, algo: str) -> tuple[dict, dict, dict]:
    """(run, agent, representation) overrides of a preset."""
    if preset == "paper":
        return {}, {}, {}
    if preset == "fast":
        agent = (
            {"gradient_steps": 2, "batch_size": 512}
            if algo != "dqn"
            else {"train_freq": 1, "batch_size": 64}
        )
        return {"num_envs": 8}, agent, {}
    if preset == "smoke":
        run = dict(
            num_seeds=2,
            total_steps=2_000,
            chunk_steps=500,
            learning_starts=200,
            buffer_capacity=2_048,
            eval_chunks=(2, 4),
            eval_trials=1,
        )
        agent = dict(hidden=(32, 32), batch_size=32)
        if algo == "dqn":
            agent.update(target_update_interval=200)
        return run, agent, dict(hidden_dim=64, latent_dim=16, model_hidden_dim=64)
    raise ConfigError(f"unknown preset {preset!r}; choose one of {', '.join(PRESETS)}")


def task_preset(name: str) -> dict:
    """The ``TrainConfig.task`` of ``--task name`` (a fresh dict; ``ConfigError`` for an
    unknown name)."""
    _choice("task", name, tuple(TASK_PRESETS))
    return copy.deepcopy(TASK_PRESETS[name])


def variant_fields(task: dict) -> tuple[str, ...]:
    """The variant fields (``wind``, ``target_motion``, ``obstacles``, ``randomisation``)
    that a ``TrainConfig.task`` turns on, sorted; ``()`` for the paper's task."""
    from jaxogn.task.variants import VARIANT_FIELDS

    return tuple(sorted(set(task) & set(VARIANT_FIELDS)))


def with_variants(task: dict, variants: dict) -> dict:
    """A run's ``TrainConfig.task`` with its variant fields replaced by ``variants``
    (e.g. ``task_preset(name)``), and its other overrides (targets, episode time, ...)
    kept, so that a run evaluated under a variant keeps its protocol. A fresh dict."""
    swapped = variant_fields(task)
    kept = {k: v for k, v in task.items() if k not in swapped}
    return copy.deepcopy(kept | variants)


def hparams_of(
    agent: AgentConfig, representation: ReprConfig, task: dict | None = None
) -> dict[str, float]:
    """The ``HPARAMS`` values of a config (``task``: its ``TrainConfig.task``; the task
    switches take ``TaskParams``' defaults where it does not set them)."""
    from jaxogn.task.params import TaskParams

    sections = {"agent": agent, "repr": representation, "task": TaskParams}
    task = task or {}

    def value(section: str, name: str) -> float:
        if section == "task" and name in task:
            return float(task[name])
        return float(getattr(sections[section], name))

    return {name: value(s, f) for name, (s, f) in hparam_table().items()}


def make_config(
    algo: str = "td3",
    repr: str = "amelpred-sto",
    preset: str = "paper",
    agent: dict | None = None,
    representation: dict | None = None,
    protocol: str = "paper",
    **run,
) -> TrainConfig:
    """Resolve defaults: the algorithm's, the representation's, the preset's, the
    protocol's (``jaxogn.protocol``), then the explicit overrides (``agent`` and
    ``representation`` dicts, run fields as keywords; a ``task`` dict is merged over
    the protocol's task fields). Raises ``ConfigError`` with a one-line reason when the
    result is invalid."""
    _choice("algorithm", algo, algorithms())
    _choice("representation", repr, representations())
    p_run, p_agent, p_repr = _preset_fields(preset, algo)
    try:
        proto = protocols.overrides(protocol, algo, repr)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    base_agent = AgentConfig.defaults(algo, with_repr=repr != "none")
    base_repr = ReprConfig.defaults(repr)
    run = {**p_run, **proto["run"], **run}
    run["task"] = {**proto["task"], **run.get("task", {})}
    try:
        agent_cfg = dataclasses.replace(
            base_agent, **{**p_agent, **proto["agent"], **(agent or {})}
        )
        repr_cfg = dataclasses.replace(
            base_repr, **{**p_repr, **proto["repr"], **(representation or {})}
        )
        cfg = TrainConfig(agent=agent_cfg, repr=repr_cfg, preset=preset, protocol=protocol, **run)
    except TypeError as e:
        raise ConfigError(f"unknown config field: {e}") from None
    validate(cfg)
    return cfg


def _choice(what: str, value, choices) -> None:
    if value not in choices:
        raise ConfigError(f"unknown {what} {value!r}; choose one of {', '.join(choices)}")


def validate(cfg: TrainConfig) -> TrainConfig:
    """Check a config before any compilation; raise ``ConfigError`` (one line)."""
    a, r = cfg.agent, cfg.repr
    _choice("algorithm", a.algo, algorithms())
    _choice("representation", r.kind, representations())
    _choice("observation", cfg.observation, OBSERVATIONS)
    _choice("backend", cfg.backend, BACKENDS)
    _check_env(cfg)
    if a.algo == "dqn" and r.kind in continuous_only():
        raise ConfigError(
            f"representation {r.kind!r} needs continuous actions; "
            "it cannot be combined with DQN (use td3 or sac)"
        )
    positive = {
        "num_seeds": cfg.num_seeds,
        "total_steps": cfg.total_steps,
        "chunk_steps": cfg.chunk_steps,
        "num_envs": cfg.num_envs,
        "buffer_capacity": cfg.buffer_capacity,
        "eval_trials": cfg.eval_trials,
        "batch_size": a.batch_size,
        "train_freq": a.train_freq,
        "gradient_steps": a.gradient_steps,
        "target_update_interval": a.target_update_interval,
        "policy_delay": a.policy_delay,
        "lr": a.lr,
    }
    _require_positive(positive)
    counters = {k: v for k, v in positive.items() if isinstance(v, int)}
    _require_int32({**counters, "seed": cfg.seed, "learning_starts": cfg.learning_starts})
    if not a.hidden or min(a.hidden) <= 0:
        raise ConfigError(f"hidden sizes must be positive, got {a.hidden}")
    for name, value in {"gamma": a.gamma, "tau": a.tau}.items():
        if not 0 < value <= 1:
            raise ConfigError(f"{name} must be in (0, 1], got {value}")
    check_repr_config(r)
    if cfg.learning_starts < 0:
        raise ConfigError(f"learning_starts must be >= 0, got {cfg.learning_starts}")
    if cfg.learning_starts > cfg.total_steps:
        raise ConfigError(
            f"learning_starts ({cfg.learning_starts}) > total steps "
            f"({cfg.total_steps}): the agent would never learn"
        )
    if not isinstance(cfg.sample_before_add, bool):
        raise ConfigError(f"sample_before_add must be true or false, got {cfg.sample_before_add!r}")
    if cfg.sample_before_add and cfg.learning_starts < cfg.num_envs:
        raise ConfigError(
            f"sample_before_add needs learning_starts >= num_envs ({cfg.num_envs}), got "
            f"{cfg.learning_starts}: the first update would sample an empty buffer"
        )
    if a.batch_size > cfg.buffer_capacity:
        raise ConfigError(f"batch size ({a.batch_size}) > buffer capacity ({cfg.buffer_capacity})")
    if cfg.chunk_steps % cfg.num_envs:
        raise ConfigError(
            f"chunk_steps ({cfg.chunk_steps}) must be a multiple of num_envs ({cfg.num_envs})"
        )
    if cfg.total_steps % cfg.chunk_steps:
        raise ConfigError(
            f"total steps ({cfg.total_steps}) must be a multiple of chunk_steps ({cfg.chunk_steps})"
        )
    bad = [c for c in cfg.eval_chunks if not 1 <= c <= cfg.num_chunks]
    if bad or list(cfg.eval_chunks) != sorted(set(cfg.eval_chunks)):
        raise ConfigError(
            f"eval_chunks {cfg.eval_chunks} must be increasing and within 1..{cfg.num_chunks}"
        )
    _check_task(cfg)
    _check_protocol(cfg)
    return cfg


def _check_protocol(cfg: TrainConfig) -> None:
    """A known protocol, a positive evaluation cap (OGN), boolean switches."""
    try:
        protocols.parse(cfg.protocol)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    cap = cfg.eval_max_steps
    if cap is not None and (isinstance(cap, bool) or not isinstance(cap, int) or cap < 1):
        raise ConfigError(f"eval_max_steps must be an integer >= 1 or None, got {cap!r}")
    _check_switches(cfg.agent, "agent")


def env_family(env: str) -> tuple[str, str]:
    """'gymnax:Pendulum-v1' -> ('gymnax', 'Pendulum-v1'); 'ogn' -> ('ogn', '');
    ``ConfigError`` for anything else."""
    family, _, name = env.partition(":")
    if not (env == "ogn" or (family in ENV_FAMILIES[1:] and name)):
        raise ConfigError(
            f"unknown env {env!r}; use 'ogn', 'gymnax:<id>' (e.g. gymnax:Pendulum-v1), "
            "'brax:<name>' (e.g. brax:inverted_pendulum) or 'custom:<name>' (an env object "
            "passed to make_train)"
        )
    return family, name


def _check_env(cfg: TrainConfig) -> None:
    """A known env family; the OGN-only fields at their defaults for other envs."""
    if env_family(cfg.env)[0] == "ogn":
        return
    default = TrainConfig()
    fields = ("observation", "backend", "task", "eval_max_steps")
    changed = [f for f in fields if getattr(cfg, f) != getattr(default, f)]
    if changed:
        raise ConfigError(
            f"{', '.join(changed)}: options of the OGN env, not of {cfg.env} "
            "(it has its own observation and dynamics)"
        )


def _require_positive(values: dict) -> None:
    """``ConfigError`` naming the first of ``values`` (name -> number) that is not > 0."""
    for name, value in values.items():
        if not value > 0:
            raise ConfigError(f"{name} must be > 0, got {value}")


#: The largest integer JAX's default int32 counters, indices and keys hold.
INT32_MAX = 2**31 - 1


def _require_int32(values: dict) -> None:
    """``ConfigError`` naming the first of ``values`` (name -> int) above ``INT32_MAX``."""
    for name, value in values.items():
        if value > INT32_MAX:
            raise ConfigError(
                f"{name} ({value}) must be at most {INT32_MAX} (JAX counts it in int32)"
            )


def check_repr_config(r: ReprConfig) -> ReprConfig:
    """Check the representation settings (``ConfigError``, one line); used by
    ``validate`` and by ``make_representation`` for configs built by hand."""
    positive = {
        "latent_dim": r.latent_dim,
        "hidden_dim": r.hidden_dim,
        "model_hidden_dim": r.model_hidden_dim,
        "repr lr": r.lr,
        "temperature": r.temperature,
        "min_std": r.min_std,
    }
    _require_positive(positive)
    if not 0 < r.tau <= 1:
        raise ConfigError(f"repr tau must be in (0, 1], got {r.tau}")
    if r.coef < 0:
        raise ConfigError(f"repr_coef must be >= 0 (the representation loss weight), got {r.coef}")
    _check_switches(r, "repr")
    return r


def _check_switches(section_config, section: str) -> None:
    """The ``BOOLEAN_HPARAMS`` of one config section are bools (``ConfigError``)."""
    table = hparam_table()
    for name in boolean_hparams():
        where, field = table[name]
        value = getattr(section_config, field) if where == section else True
        if not isinstance(value, bool):
            raise ConfigError(f"{field} must be true or false, got {value!r}")


def _check_task(cfg: TrainConfig):
    """The run's ``TaskParams``: task overrides must name its fields and give valid
    values (``ConfigError``)."""
    try:
        return cfg.task_params
    except (TypeError, ValueError) as e:
        raise ConfigError(f"task override: {e}") from None
