"""Structured configs (Hydra/OmegaConf schemas) and value checks.

The schema rejects unknown keys and wrongly typed values when Hydra composes the config; the
:func:`validate_config` checks ranges and choices and raises a one-line :class:`ConfigError`.

``dynamics.continuity`` is the node of one continuity option (:mod:`ccil_rl.objectives.continuity`): the
``dynamics/continuity`` group picks it, :func:`register_configs` stores each registered option's fields and
defaults for its YAML, and :func:`validate_config` checks it with the option's own ``validate``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf

from ccil_rl.errors import check
from ccil_rl.methods import METHOD_NAMES
from ccil_rl.labels.labeler import INITS as LABEL_INITS, MODES, SOLVERS
from ccil_rl.objectives.continuity import CONTINUITY, NoContinuity, continuity_node, make_continuity, unflatten_dynamics
from ccil_rl.transforms import NOISE_MODES

ACTIVATIONS = ("relu", "tanh", "elu")
EPOCHS_OVER = ("training_set", "expert_data")
DATA_SOURCES = ("expert", "npz", "d4rl_paper", "release_pickle", "minari", "d4rl")


@dataclass
class TaskConfig:
    name: str = MISSING
    demos: Optional[int] = None  # None: the task's demonstration count (appendix Table 3)


@dataclass
class DataConfig:
    source: str = "expert"  # expert: collect with the task's expert; npz: load data.path; d4rl_paper: the paper's data
    path: Optional[str] = None
    dataset_id: Optional[str] = None  # minari / d4rl: the dataset's name (e.g. mujoco/hopper/expert-v0, hopper-expert-v2)
    root: Optional[str] = None  # d4rl: TorchRL's dataset cache folder (default ~/.cache/torchrl/d4rl)
    evaluate_expert: bool = True  # False where the task's expert is not the demonstrator (e.g. d4rl_paper)
    seed: int = 0  # seed of the demonstration rollouts
    validation_fraction: float = 0.1  # episodes held out to measure the dynamics model's error


@dataclass
class DynamicsSelectionConfig:
    mode: str = "fixed"  # fixed: the configured model; bound: the candidate with the smallest error bound (D.3)
    lipschitz: list[float] = field(default_factory=lambda: [2.0, 3.0, 5.0, 10.0])  # L̄ grid
    penalty_weight: list[float] = field(default_factory=lambda: [0.3, 0.5])  # λ grid
    sampling_sigma: list[float] = field(default_factory=lambda: [1e-4, 3e-4, 5e-4])  # σ grid
    include_unconstrained: bool = True
    max_steps: Optional[int] = None  # optimiser steps per candidate (on top of the budget's cap)
    retrain: bool = False  # after choosing on capped candidates, train the chosen one with the budget's steps


@dataclass
class DynamicsConfig:
    # the continuity option's node: name and its settings (conf/dynamics/continuity/<name>.yaml; the fields and
    # defaults of its class in ccil_rl.objectives.continuity). Untyped here, so that a task's settings for its
    # own option may sit beside another option chosen on the command line (validate_config drops them).
    continuity: Any = field(default_factory=lambda: continuity_node(NoContinuity()))
    hidden: list[int] = field(default_factory=lambda: [512, 512])
    activation: str = "relu"
    epochs: float = 100
    batch_size: int = 512
    lr: float = 1e-3
    weight_decay: float = 1e-5
    selection: DynamicsSelectionConfig = field(default_factory=DynamicsSelectionConfig)


@dataclass
class LabelsConfig:
    mode: str = "disturbed_action"
    solver: str = "explicit"
    # where the solvers start, and so where the explicit solver evaluates f: target (the state the label must
    # reach: s*_t for BackTrack, s*_{t+1} for DisturbedAction, the release's backward Euler) or expert_state (s*_t)
    init: str = "target"
    dynamics: str = "learned"  # learned: the trained model; true: the task's true_dynamics (Algorithm 2)
    num_draws: int = 20
    action_noise: float = 1e-5
    tolerance: float = 1e-5
    max_iterations: int = 50
    max_distance: Optional[float] = None  # ε_rej
    error_quantile: Optional[float] = None


@dataclass
class PolicyConfig:
    name: str = "custom"  # the policy class a run used: release (the authors' 256x256 + tanh), mlp64 (appendix D.3)
    hidden: list[int] = field(default_factory=lambda: [256, 256])
    activation: str = "relu"
    tanh_output: bool = True
    obs_std_eps: float = 0.0  # added to the input standardisation's std (d3rlpy's scaler: 1e-3)
    epochs: float = 100  # passes over what epochs_over names
    # training_set: epochs over the method's own training set (expert + labels for CCIL; the release's rule);
    # expert_data: epochs over the expert data, so every method gets the same number of steps
    epochs_over: str = "training_set"
    batch_size: int = 512
    lr: float = 1e-3
    expert_fraction: Optional[float] = 0.5  # share of each CCIL batch from expert data; None: by size


@dataclass
class NoiseBCConfig:
    sigma: float = 0.01  # in units of the data's per-dimension std
    mode: str = "gaussian"


@dataclass
class EvalConfig:
    observation_noise: float = 0.0
    action_noise: float = 0.0
    seed_offset: int = 10_000  # evaluation env seed = seed_offset + training seed


@dataclass
class BudgetConfig:
    name: str = MISSING
    seeds: list[int] = field(default_factory=lambda: [0])
    eval_episodes: int = 100
    max_dynamics_steps: Optional[int] = None
    max_policy_steps: Optional[int] = None
    demos: Optional[int] = None  # cap on the demonstration count
    validation_episodes: int = 10  # episodes of each learning-curve probe on validation seeds (0: no probes)
    max_episode_steps: Optional[int] = None  # cap on demonstration and evaluation episode length (None: the task's)


@dataclass
class RobustnessConfig:
    enabled: bool = False  # label-action error, perturbation sweep and label certificates (ccil_rl.robustness)
    levels: list[float] = field(default_factory=lambda: [0.0, 0.01, 0.03, 0.1])  # perturbation sizes σ in [0, 1]
    kick_levels: list[float] = field(default_factory=lambda: [0.0, 0.3, 1.0, 3.0])  # velocity impulses, raw units
    episodes: int = 20  # evaluation episodes per level, on the evaluation seeds


@dataclass
class LoggerConfig:
    backend: str = "csv"  # csv | tensorboard | wandb | none


@dataclass
class Config:
    task: TaskConfig = field(default_factory=TaskConfig)
    data: DataConfig = field(default_factory=DataConfig)
    dynamics: DynamicsConfig = field(default_factory=DynamicsConfig)
    labels: LabelsConfig = field(default_factory=LabelsConfig)
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    noisebc: NoiseBCConfig = field(default_factory=NoiseBCConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    budget: BudgetConfig = field(default_factory=BudgetConfig)
    robustness: RobustnessConfig = field(default_factory=RobustnessConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    methods: list[str] = field(default_factory=lambda: list(METHOD_NAMES))
    seeds: Optional[list[int]] = None  # None: the budget's seeds
    progress: bool = True
    resume: bool = True  # reuse finished seeds of an earlier run in the same directory and config
    threads: Optional[int] = None
    video: bool = False  # write one animated episode per method and seed to <run dir>/videos/
    checkpoint_every: int = 1000  # optimiser steps between Trainer checkpoints (a killed run resumes from the last)


def register_configs() -> None:
    """Register the schema as ``ccil_schema`` in Hydra's ConfigStore, and each registered continuity option's
    node (its name, fields and defaults) as ``continuity_defaults/<name>``, which its YAML
    ``conf/dynamics/continuity/<name>.yaml`` starts from."""
    store = ConfigStore.instance()
    store.store(name="ccil_schema", node=Config)
    for name, option in CONTINUITY.items():
        store.store(group="continuity_defaults", name=name, node=continuity_node(option()))


def config_from_record(config: Any) -> DictConfig:
    """The config a ``results.json`` (``"config"``) or a run directory (``.hydra/config.yaml``) recorded, over the
    schema's defaults, its continuity node as :func:`validate_config` leaves it; a dynamics config recorded before
    continuity options were nodes (flat fields) is read into the node layout."""
    container = OmegaConf.to_container(config, resolve=True) if isinstance(config, DictConfig) else dict(config)
    if "dynamics" in container:
        container["dynamics"] = unflatten_dynamics(container["dynamics"])
    cfg = OmegaConf.merge(OmegaConf.structured(Config), container)
    cfg.dynamics.continuity = continuity_node(make_continuity(cfg.dynamics.continuity))
    return cfg


def validate_config(cfg: Any) -> None:
    """Range and choice checks that a type schema cannot express; raises :class:`ConfigError`.

    ``dynamics.continuity`` is checked by its option (:func:`~ccil_rl.objectives.continuity.make_continuity`) and
    set to that option's node: settings the node carries for other options (a task's, for its own option) go.
    """
    d, lab, pol, nb, bud = cfg.dynamics, cfg.labels, cfg.policy, cfg.noisebc, cfg.budget
    check(cfg.data.source in DATA_SOURCES, "data.source", f"one of {DATA_SOURCES}", cfg.data.source)
    check(cfg.data.source not in ("npz", "release_pickle") or bool(cfg.data.path), "data.path",
           f"a file path with data.source={cfg.data.source}", cfg.data.path)
    check(cfg.data.source not in ("minari", "d4rl") or bool(cfg.data.dataset_id), "data.dataset_id",
           f"a dataset name with data.source={cfg.data.source}", cfg.data.dataset_id)
    check(0 <= cfg.data.validation_fraction < 1, "data.validation_fraction", "a value in [0, 1)", cfg.data.validation_fraction)
    d.continuity = continuity_node(make_continuity(d.continuity, "dynamics.continuity"))
    check(d.activation in ACTIVATIONS, "dynamics.activation", f"one of {ACTIVATIONS}", d.activation)
    check(pol.activation in ACTIVATIONS, "policy.activation", f"one of {ACTIVATIONS}", pol.activation)
    for name, value in (("dynamics.hidden", d.hidden), ("policy.hidden", pol.hidden)):
        check(len(value) > 0 and all(h > 0 for h in value), name, "a non-empty list of positive layer sizes", list(value))
    for name, value in (
        ("dynamics.lr", d.lr), ("policy.lr", pol.lr),
    ):
        check(value > 0, name, "a positive number", value)
    for name, value in (
        ("dynamics.weight_decay", d.weight_decay), ("dynamics.epochs", d.epochs), ("policy.epochs", pol.epochs),
        ("policy.obs_std_eps", pol.obs_std_eps),
        ("labels.action_noise", lab.action_noise), ("noisebc.sigma", nb.sigma),
        ("eval.observation_noise", cfg.eval.observation_noise), ("eval.action_noise", cfg.eval.action_noise),
    ):
        check(value >= 0, name, "a non-negative number", value)
    for name, value in (
        ("dynamics.batch_size", d.batch_size), ("policy.batch_size", pol.batch_size),
        ("labels.num_draws", lab.num_draws), ("labels.max_iterations", lab.max_iterations),
        ("budget.eval_episodes", bud.eval_episodes),
    ):
        check(value >= 1, name, "an integer of at least 1", value)
    sel = d.selection
    check(sel.mode in ("fixed", "bound"), "dynamics.selection.mode", "'fixed' or 'bound'", sel.mode)
    check(sel.mode == "fixed" or bool(sel.include_unconstrained or (sel.lipschitz and sel.penalty_weight and sel.sampling_sigma)),
           "dynamics.selection", "at least one candidate", dict(sel))
    check(sel.max_steps is None or sel.max_steps >= 1, "dynamics.selection.max_steps", "a positive integer or null", sel.max_steps)
    check(not sel.retrain or sel.max_steps is not None, "dynamics.selection.retrain",
           "false unless dynamics.selection.max_steps caps the candidates (uncapped, the chosen one is already fully trained)",
           sel.retrain)
    check(lab.mode in MODES, "labels.mode", f"one of {MODES}", lab.mode)
    check(lab.solver in SOLVERS, "labels.solver", f"one of {SOLVERS}", lab.solver)
    check(lab.init in LABEL_INITS, "labels.init", f"one of {LABEL_INITS}", lab.init)
    check(pol.epochs_over in EPOCHS_OVER, "policy.epochs_over", f"one of {EPOCHS_OVER}", pol.epochs_over)
    check(lab.dynamics in ("learned", "true"), "labels.dynamics", "'learned' or 'true'", lab.dynamics)
    check(lab.tolerance > 0, "labels.tolerance", "a positive number (ε_opt)", lab.tolerance)
    check(lab.max_distance is None or lab.max_distance >= 0, "labels.max_distance", "a non-negative number or null (ε_rej)", lab.max_distance)
    check(lab.error_quantile is None or 0 <= lab.error_quantile <= 1, "labels.error_quantile", "a value in [0, 1] or null", lab.error_quantile)
    check(pol.expert_fraction is None or 0 < pol.expert_fraction < 1, "policy.expert_fraction", "a value in (0, 1) or null", pol.expert_fraction)
    check(nb.mode in NOISE_MODES, "noisebc.mode", f"one of {NOISE_MODES}", nb.mode)
    check(cfg.eval.observation_noise <= 1 and cfg.eval.action_noise <= 1, "eval.observation_noise/action_noise", "values in [0, 1]", (cfg.eval.observation_noise, cfg.eval.action_noise))
    check(len(cfg.methods) > 0 and all(m in METHOD_NAMES for m in cfg.methods), "methods", f"a non-empty list drawn from {METHOD_NAMES}", list(cfg.methods))
    seeds = cfg.seeds if cfg.seeds is not None else bud.seeds
    check(len(seeds) > 0 and len(set(seeds)) == len(seeds), "seeds", "a non-empty list of distinct integers", list(seeds))
    check(bud.max_dynamics_steps is None or bud.max_dynamics_steps >= 1, "budget.max_dynamics_steps", "a positive integer or null", bud.max_dynamics_steps)
    check(bud.max_policy_steps is None or bud.max_policy_steps >= 1, "budget.max_policy_steps", "a positive integer or null", bud.max_policy_steps)
    check(cfg.task.demos is None or cfg.task.demos >= 1, "task.demos", "a positive integer or null", cfg.task.demos)
    check(bud.max_episode_steps is None or bud.max_episode_steps >= 2, "budget.max_episode_steps", "an integer of at least 2 or null", bud.max_episode_steps)
    check(bud.validation_episodes >= 0, "budget.validation_episodes", "a non-negative integer", bud.validation_episodes)
    check(bud.demos is None or bud.demos >= 1, "budget.demos", "a positive integer or null", bud.demos)
    check(cfg.logger.backend in ("csv", "tensorboard", "wandb", "none"), "logger.backend", "csv, tensorboard, wandb or none", cfg.logger.backend)
    check(cfg.threads is None or cfg.threads >= 1, "threads", "a positive integer or null", cfg.threads)
    rob = cfg.robustness
    check(len(rob.levels) > 0 and all(0.0 <= level <= 1.0 for level in rob.levels), "robustness.levels",
           "a non-empty list of perturbation sizes in [0, 1]", list(rob.levels))
    check(len(rob.kick_levels) > 0 and all(level >= 0 for level in rob.kick_levels), "robustness.kick_levels",
           "a non-empty list of non-negative impulse sizes", list(rob.kick_levels))
    check(rob.episodes >= 1, "robustness.episodes", "a positive number of episodes", rob.episodes)
    check(cfg.checkpoint_every >= 1, "checkpoint_every", "a positive number of optimiser steps", cfg.checkpoint_every)
