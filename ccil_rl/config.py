"""Structured configs (Hydra/OmegaConf schemas), each field declared with its contract, and value checks.

The schema rejects unknown keys and wrongly typed values when Hydra composes the config. Every field is a
:func:`~ccil_rl.config_fields.setting`: its doc, its range or choice rule and whether it affects results sit with
it. :func:`validate_config` applies the rules (a one-line :class:`ConfigError`) and then the checks that relate
several fields; :func:`~ccil_rl.run.cache.config_hash` and ``docs/config.md`` (:mod:`ccil_rl.config_docs`) read
the same declarations.

``dynamics.continuity`` is the node of one continuity option (:mod:`ccil_rl.objectives.continuity`): the
``dynamics/continuity`` group picks it, :func:`register_configs` stores each registered option's fields and
defaults for its YAML, and :func:`validate_config` checks it with the option's own ``validate``.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional, Sequence

from hydra import compose, initialize_config_dir
from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf

from ccil_rl.config_fields import (
    Rule, at_least, group, interval, non_empty_list, non_negative, one_of, optional, positive, setting, walk,
)
from ccil_rl.errors import check
from ccil_rl.methods import METHOD_NAMES
from ccil_rl.labels.labeler import INITS as LABEL_INITS, MODES, SOLVERS
from ccil_rl.protocol.candidates import axes_from_config
from ccil_rl.objectives.continuity import CONTINUITY, NoContinuity, continuity_node, make_continuity, unflatten_dynamics
from ccil_rl.transforms import NOISE_MODES

ACTIVATIONS = ("relu", "tanh", "elu")
EPOCHS_OVER = ("training_set", "expert_data")
OBS_SCALER_ON = ("training_set", "expert_data")
CONF_DIR = Path(__file__).resolve().parents[1] / "conf"  # the Hydra configs of python -m ccil_rl
DATA_SOURCES = ("expert", "npz", "d4rl_paper", "release_pickle", "minari", "d4rl")
LOGGER_BACKENDS = ("csv", "tensorboard", "wandb", "none")

POSITIVE = positive()
NON_NEGATIVE = non_negative()
AT_LEAST_1 = at_least(1)
POSITIVE_INT = at_least(1, "a positive integer")
LAYER_SIZES = non_empty_list(lambda h: h > 0, "a non-empty list of positive layer sizes", 0)


@dataclass
class TaskConfig:
    name: str = setting(MISSING, "the task (a key of ccil_rl.tasks.TASKS, or gym: any gymnasium env, see task.env_id; "
                        "conf/task/<name>.yaml sets the rest)")
    demos: Optional[int] = setting(None, "demonstration episodes; null: the task's count (appendix Table 3)",
                                   optional(POSITIVE_INT))
    observe_progress: bool = setting(True, "drone tasks: the observation's 21st value, the episode progress τ; false: "
                                     "the release's 20 values (ccil_rl.domains.drone.without_progress)", earlier=True)
    actuation_noise_rpm: Optional[float] = setting(None, "drone tasks: std of the Gaussian noise on the RPMs the "
                                                   "expert's demonstrations execute, labelled with its clean command; "
                                                   "null: the release's 0.1", optional(NON_NEGATIVE), earlier=None)
    mujoco_model: str = setting("v5", "MuJoCo tasks: the model files, gymnasium v5's or 'd4rl', those the paper's D4RL "
                                "data were recorded with (Walker2d's right foot friction 0.9, not v5's 1.9; "
                                "data=d4rl_paper sets it)", one_of(("v5", "d4rl")), earlier="v5")
    # task=gym only (conf/task/gym.yaml): the env is read off its own spaces (ccil_rl.run.task)
    env_id: Optional[str] = setting(None, "task=gym: the gymnasium env id (e.g. InvertedDoublePendulum-v5); null: "
                                    "task.entry_point, or the env a data=minari dataset records", earlier=None)
    entry_point: Optional[str] = setting(None, "task=gym: package.module:function returning a gymnasium.Env, for an "
                                         "env that is not registered", earlier=None)
    env_kwargs: dict[str, Any] = setting({}, "task=gym: keyword arguments for the env (on the command line: "
                                         "+task.env_kwargs.<name>=<value>)", earlier={})
    max_episode_steps: Optional[int] = setting(None, "task=gym: the episode's time limit; null: the env's own",
                                               optional(POSITIVE_INT), earlier=None)
    success_key: Optional[str] = setting(None, "task=gym: the info key of the env's success flag; null: no success "
                                         "rate", earlier=None)
    expert: Optional[str] = setting(None, "task=gym: package.module:function returning the expert policy "
                                    "(observation -> action); null: no expert (demonstrations from data)", earlier=None)
    true_dynamics: Optional[str] = setting(None, "task=gym: package.module:function (observation, action) -> next "
                                           "observation, for labels.dynamics=true and oracle label errors; null: none",
                                           earlier=None)


@dataclass
class DataConfig:
    source: str = setting("expert", "where the demonstrations come from: expert (collected with the task's expert), "
                          "npz or release_pickle (data.path), d4rl_paper (the paper's data), minari or d4rl "
                          "(data.dataset_id)", one_of(DATA_SOURCES))
    path: Optional[str] = setting(None, "the demonstrations file; required with data.source=npz or release_pickle")
    dataset_id: Optional[str] = setting(None, "minari / d4rl: the dataset's name (e.g. mujoco/hopper/expert-v0, "
                                        "hopper-expert-v2); required with those sources")
    root: Optional[str] = setting(None, "d4rl: TorchRL's dataset cache folder (null: ~/.cache/torchrl/d4rl); minari: "
                                  "the datasets folder (null: $MINARI_DATASETS_PATH, else ~/.minari/datasets)")
    evaluate_expert: bool = setting(True, "evaluate the task's expert beside the methods; false where it is not the "
                                    "demonstrator (e.g. d4rl_paper)")
    seed: int = setting(0, "env seed of the expert's demonstration rollouts")
    chunk_episodes: int = setting(250, "expert episodes rolled out at once when collecting: memory holds the "
                                  "demonstrations and one chunk's rollout; chunk k is seeded data.seed + k·chunk_episodes "
                                  "(ccil_rl.data.demos.collect_in_chunks)", at_least(1, "a positive number of episodes"),
                                  earlier=250)
    validation_fraction: float = setting(0.1, "share of the episodes held out to measure the dynamics model's "
                                         "error", interval(0, 1, open_high=True))


@dataclass
class DynamicsSelectionConfig:
    mode: str = setting("fixed", "fixed: the configured model; bound: the candidate with the smallest error bound "
                        "(appendix D.3)", one_of(("fixed", "bound"), "'fixed' or 'bound'"))
    lipschitz: list[float] = setting([2.0, 3.0, 5.0, 10.0], "the candidates' sampling-penalty Lipschitz targets L̄")
    penalty_weight: list[float] = setting([0.3, 0.5], "the candidates' penalty weights λ")
    sampling_sigma: list[float] = setting([1e-4, 3e-4, 5e-4], "the candidates' perturbation sizes σ")
    include_unconstrained: bool = setting(True, "add a model without a continuity penalty to the candidates "
                                          "(mode=bound needs at least one candidate)")
    max_steps: Optional[int] = setting(None, "optimiser steps per candidate (on top of the budget's cap); null: "
                                       "uncapped", optional(POSITIVE_INT))
    retrain: bool = setting(False, "after choosing on capped candidates, train the chosen one with the budget's "
                            "steps; needs dynamics.selection.max_steps")


@dataclass
class DynamicsConfig:
    # Untyped, so that a task's settings for its own option may sit beside another option chosen on the command
    # line (validate_config drops them).
    continuity: Any = setting(continuity_node(NoContinuity()), "the continuity option: name and its settings "
                              "(conf/dynamics/continuity/<name>.yaml; the fields of its class in "
                              "ccil_rl.objectives.continuity)")
    hidden: list[int] = setting([512, 512], "hidden layer sizes of the residual dynamics network", LAYER_SIZES)
    activation: str = setting("relu", "activation of the dynamics network", one_of(ACTIVATIONS))
    obs_std_eps: float = setting(0.0, "added to the state input standardisation's std, as policy.obs_std_eps",
                                 NON_NEGATIVE, earlier=0.0)
    epochs: float = setting(100, "passes over the training episodes' transitions (optimiser steps = "
                            "ceil(epochs · transitions / batch_size), capped by the budget)", NON_NEGATIVE)
    batch_size: int = setting(512, "transitions per optimiser step", AT_LEAST_1)
    lr: float = setting(1e-3, "learning rate of the dynamics model's optimiser", POSITIVE)
    weight_decay: float = setting(1e-5, "weight decay of the dynamics model's optimiser", NON_NEGATIVE)
    selection: DynamicsSelectionConfig = group(DynamicsSelectionConfig, "model selection among candidate "
                                               "dynamics models (appendix D.3)")


@dataclass
class LabelsConfig:
    mode: str = setting("disturbed_action", "the labels: backtrack (BackTrack) or disturbed_action "
                        "(DisturbedAction)", one_of(MODES))
    solver: str = setting("explicit", "root finder: explicit (one fixed-point step), fixed_point (iterated to the "
                          "root), newton or broyden (an exact root as newton's, from one Jacobian a label updated by "
                          "rank one after each step: a pass of f an iteration instead of a pass per state dimension)",
                          one_of(SOLVERS))
    init: str = setting("target", "where the solvers start, and so where the explicit solver evaluates f: target "
                        "(the state the label must reach: s*_t for BackTrack, s*_{t+1} for DisturbedAction, the "
                        "release's backward Euler) or expert_state (s*_t)", one_of(LABEL_INITS))
    dynamics: str = setting("learned", "learned: the trained model; true: the task's true_dynamics (Algorithm 2)",
                            one_of(("learned", "true"), "'learned' or 'true'"))
    num_draws: int = setting(20, "DisturbedAction: action draws per expert transition", AT_LEAST_1)
    action_noise: float = setting(1e-5, "DisturbedAction: δ, the std of the action disturbance", NON_NEGATIVE)
    tolerance: float = setting(1e-5, "ε_opt: the root-residual norm under which an implicit solver's root counts "
                               "as converged", positive("a positive number (ε_opt)"))
    max_iterations: int = setting(50, "iterations of the implicit solvers", AT_LEAST_1)
    max_distance: Optional[float] = setting(None, "ε_rej: labels farther than this from the expert state are "
                                            "rejected; null: no limit",
                                            optional(NON_NEGATIVE, "a non-negative number or null (ε_rej)"))
    error_quantile: Optional[float] = setting(None, "keep only labels whose estimated label error is within this "
                                              "quantile of the converged ones; null: keep all",
                                              optional(interval(0, 1)))
    max_transitions: Optional[int] = setting(None, "label a uniform sample of this many expert transitions (a "
                                             "fixed seed per training seed), so the label stage's cost stops growing "
                                             "with the demonstrations; null: every one", optional(POSITIVE_INT),
                                             earlier=None)


@dataclass
class PolicyConfig:
    name: str = setting("custom", "the policy class a run used: release (the authors' 256x256 + tanh), mlp64 "
                        "(appendix D.3), custom; recorded with the results")
    hidden: list[int] = setting([256, 256], "hidden layer sizes of the BC policy", LAYER_SIZES)
    activation: str = setting("relu", "activation of the policy network", one_of(ACTIVATIONS))
    tanh_output: bool = setting(True, "squash the output with tanh onto the action range (the release's d3rlpy "
                                "policy); false: a linear output, clamped to the action box")
    obs_std_eps: float = setting(0.0, "added to the input standardisation's std (d3rlpy's scaler: 1e-3)",
                                 NON_NEGATIVE, earlier=0.0)
    obs_scaler_on: str = setting("training_set", "the states the input standardisation is fitted on: training_set, "
                                 "the method's own (expert + labels for CCIL; the release's rule); expert_data, the "
                                 "demonstrations for every method, so labels cannot give a dimension the expert holds "
                                 "constant a spread that the standardisation magnifies", one_of(OBS_SCALER_ON),
                                 earlier="training_set")
    epochs: float = setting(100, "passes over what policy.epochs_over names", NON_NEGATIVE)
    epochs_over: str = setting("training_set", "training_set: epochs over the method's own training set (expert + "
                               "labels for CCIL; the release's rule); expert_data: over the expert data, so every "
                               "method gets the same number of steps", one_of(EPOCHS_OVER))
    batch_size: int = setting(512, "rows per optimiser step", AT_LEAST_1)
    lr: float = setting(1e-3, "learning rate of the policy's optimiser", POSITIVE)
    expert_fraction: Optional[float] = setting(0.5, "share of each CCIL batch drawn from the expert data; null: by "
                                               "size (uniform over expert data and labels)",
                                               optional(interval(0, 1, open_low=True, open_high=True)))


@dataclass
class NoiseBCConfig:
    sigma: float = setting(0.01, "NoiseBC's observation noise, in units of the data's per-dimension std",
                           NON_NEGATIVE)
    mode: str = setting("gaussian", "gaussian: σ·std·N(0, 1) on every row; uniform_half: the authors' release, "
                        "σ·std·U[0, 1) on a random half of each batch", one_of(NOISE_MODES))


@dataclass
class EvalConfig:
    observation_noise: float = setting(0.0, "σ_o of the perturbed evaluation: obs ← (1−σ_o)·obs + σ_o·N(0, 1); "
                                       "at most 1", NON_NEGATIVE)
    action_noise: float = setting(0.0, "σ_a of the perturbed evaluation: a ← (1−σ_a)·a + σ_a·U(action box); at "
                                  "most 1", NON_NEGATIVE)
    seed_offset: int = setting(10_000, "evaluation env seed = seed_offset + training seed (learning-curve probes: "
                               "2·seed_offset + seed)")


@dataclass
class BudgetConfig:
    name: str = setting(MISSING, "the budget's name (conf/budget/<name>.yaml); recorded with the results")
    seeds: list[int] = setting([0], "training seeds, unless the top-level seeds overrides them")
    eval_episodes: int = setting(100, "evaluation episodes per method and seed", AT_LEAST_1)
    max_dynamics_steps: Optional[int] = setting(None, "cap on the dynamics model's optimiser steps; null: uncapped",
                                                optional(POSITIVE_INT))
    max_policy_steps: Optional[int] = setting(None, "cap on each policy's optimiser steps; null: uncapped",
                                              optional(POSITIVE_INT))
    demos: Optional[int] = setting(None, "cap on the demonstration count; null: uncapped", optional(POSITIVE_INT))
    max_certificate_labels: Optional[int] = setting(None, "cap on the accepted labels the Theorem 4.2/4.3 check runs "
                                                    "on, drawn uniformly with a fixed seed (standard error of the "
                                                    "within-bound fraction at most 0.5/√n); null: every one",
                                                    optional(POSITIVE_INT), earlier=None)
    max_label_error_transitions: Optional[int] = setting(
        None, "estimate the labels' label_error (local Lipschitz × gap, whose power iterations are most of an explicit "
        "labelling's cost) at a uniform sample of this many expert transitions, drawn with a fixed seed, so its mean "
        "is a sampled figure; the labels themselves are unchanged, and labels.error_quantile still measures every "
        "one; null: every transition", optional(POSITIVE_INT), earlier=None)
    validation_episodes: int = setting(10, "episodes of each learning-curve probe on validation seeds (0: no "
                                       "probes)", at_least(0, "a non-negative integer"))
    max_episode_steps: Optional[int] = setting(None, "cap on demonstration and evaluation episode length; null: the "
                                               "task's", optional(at_least(2)))


@dataclass
class RobustnessConfig:
    enabled: bool = setting(False, "also measure label-action error, a perturbation sweep and label certificates "
                            "(ccil_rl.robustness)")
    levels: list[float] = setting([0.0, 0.01, 0.03, 0.1], "observation and action perturbation sizes σ of the "
                                  "sweep", non_empty_list(lambda x: 0.0 <= x <= 1.0, "a non-empty list of "
                                                          "perturbation sizes in [0, 1]", 1.5))
    kick_levels: list[float] = setting([0.0, 0.3, 1.0, 3.0], "velocity impulses halfway through an episode, raw "
                                       "units (tasks with a kick only)",
                                       non_empty_list(lambda x: x >= 0, "a non-empty list of non-negative impulse "
                                                      "sizes", -1.0))
    episodes: int = setting(20, "evaluation episodes per level, on the evaluation seeds",
                            at_least(1, "a positive number of episodes"))


@dataclass
class LoggerConfig:
    backend: str = setting("csv", "learning-curve logger (<run dir>/logs/): csv, tensorboard, wandb or none",
                           one_of(LOGGER_BACKENDS, "csv, tensorboard, wandb or none"))


@dataclass
class ProtocolConfig:
    development_seeds: list[int] = setting([0, 1, 2, 3, 4], "the seeds every choice is made on (python -m "
                                           "ccil_rl.protocol.select)", non_empty_list(lambda s: s >= 0, "a non-empty "
                                                                                      "list of non-negative seeds", -1))
    development_seed_offset: int = setting(50_000, "evaluation env seeds of a selection's runs: offset + seed, away "
                                           "from every held-out evaluation episode")
    held_out_seeds: list[int] = setting(list(range(100, 110)), "the seeds of the published figures: a run with any "
                                        "of them on budget=paper|paper_capped must use the task's recorded settings")
    records: Optional[str] = setting(None, "folder of the selection records; null: results/selection of the "
                                     "repository")
    allow_override: bool = setting(False, "let a held-out run use settings other than its record's; its results "
                                   "are marked as overridden")
    candidates: list[Any] = setting([], "the declared candidate set: axes {name, judge, options} decided in order "
                                    "(conf/protocol/default.yaml; docs/protocol.md)")
    varied: list[str] = setting([], "fields a study varies on purpose against the record (a data-efficiency curve "
                                "sets [task.demos]): a held-out run may differ from the record in them, and its mark "
                                "lists them", Rule("config field paths, e.g. [task.demos]",
                                                   lambda v: all(path in field_paths() for path in v),
                                                   ["task.no_such_field"]))


@dataclass
class Config:
    task: TaskConfig = group(TaskConfig, "the task and its demonstration count")
    data: DataConfig = group(DataConfig, "the demonstrations")
    dynamics: DynamicsConfig = group(DynamicsConfig, "the learned dynamics model and its continuity option")
    labels: LabelsConfig = group(LabelsConfig, "corrective labels (ccil_rl.labels.labeler)")
    policy: PolicyConfig = group(PolicyConfig, "the BC policy every method trains")
    noisebc: NoiseBCConfig = group(NoiseBCConfig, "the NoiseBC baseline's noise")
    eval: EvalConfig = group(EvalConfig, "evaluation perturbations and seeds")
    budget: BudgetConfig = group(BudgetConfig, "seeds, episodes and training caps (conf/budget/<name>.yaml)")
    robustness: RobustnessConfig = group(RobustnessConfig, "the optional robustness measurements")
    logger: LoggerConfig = group(LoggerConfig, "learning-curve logging", affects_results=False)
    protocol: ProtocolConfig = group(ProtocolConfig, "how settings are chosen and held-out runs checked "
                                     "(docs/protocol.md)", affects_results=False)
    methods: list[str] = setting(list(METHOD_NAMES), "the methods to train and compare",
                                 non_empty_list(lambda m: m in METHOD_NAMES,
                                                f"a non-empty list drawn from {METHOD_NAMES}", "not-a-method"))
    seeds: Optional[list[int]] = setting(None, "training seeds; null: budget.seeds (each seed is cached on its own)",
                                         affects_results=False)
    progress: bool = setting(True, "progress lines and bars on stderr", affects_results=False)
    resume: bool = setting(True, "reuse finished seeds of an earlier run in the same directory and config",
                           affects_results=False)
    threads: Optional[int] = setting(None, "torch intra-op threads; null: torch's default", optional(POSITIVE_INT),
                                     affects_results=False)
    video: bool = setting(False, "write one animated episode per method and seed to <run dir>/videos/",
                          affects_results=False)
    shared_cache: Optional[str] = setting(None, "a folder runs share for what they would otherwise compute again: "
                                          "collected demonstrations, finished dynamics models and the expert's "
                                          "evaluations, each kept under a key of what it depends on; null: the run "
                                          "directory's own cache",
                                          affects_results=False)
    checkpoint_every: int = setting(1000, "optimiser steps between Trainer checkpoints (a killed run resumes from "
                                    "the last)", at_least(1, "a positive number of optimiser steps"),
                                    affects_results=False)


def register_configs() -> None:
    """Register the schema as ``ccil_schema`` in Hydra's ConfigStore, and each registered continuity option's
    node (its name, fields and defaults) as ``continuity_defaults/<name>``, which its YAML
    ``conf/dynamics/continuity/<name>.yaml`` starts from."""
    store = ConfigStore.instance()
    store.store(name="ccil_schema", node=Config)
    for name, option in CONTINUITY.items():
        store.store(group="continuity_defaults", name=name, node=continuity_node(option()))


def compose_config(overrides: Sequence[str]) -> DictConfig:
    """The config ``python -m ccil_rl OVERRIDES`` would run (``conf/`` of the repository, this schema)."""
    register_configs()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("config", overrides=list(overrides))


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


def field_paths() -> set[str]:
    """The dotted path of every field of the schema."""
    return {entry.path for entry in walk(Config)}


def validate_config(cfg: Any) -> None:
    """Each field's rule, then the checks across fields; raises a one-line :class:`ConfigError` naming the field.

    ``dynamics.continuity`` is checked by its option (:func:`~ccil_rl.objectives.continuity.make_continuity`) and
    set to that option's node: settings the node carries for other options (a task's, for its own option) go.
    """
    for entry in walk(Config):
        if entry.rule is not None:
            value = OmegaConf.select(cfg, entry.path)
            if OmegaConf.is_config(value):
                value = OmegaConf.to_container(value, resolve=True)
            check(entry.rule.holds(value), entry.path, entry.rule.wants, value)
    data, d, sel, ev = cfg.data, cfg.dynamics, cfg.dynamics.selection, cfg.eval
    check(data.source not in ("npz", "release_pickle") or bool(data.path), "data.path",
          f"a file path with data.source={data.source}", data.path)
    check(data.source not in ("minari", "d4rl") or bool(data.dataset_id), "data.dataset_id",
          f"a dataset name with data.source={data.source}", data.dataset_id)
    d.continuity = continuity_node(make_continuity(d.continuity, "dynamics.continuity"))
    check(sel.mode == "fixed" or bool(sel.include_unconstrained or (sel.lipschitz and sel.penalty_weight and sel.sampling_sigma)),
          "dynamics.selection", "at least one candidate", dict(sel))
    check(not sel.retrain or sel.max_steps is not None, "dynamics.selection.retrain",
          "false unless dynamics.selection.max_steps caps the candidates (uncapped, the chosen one is already fully trained)",
          sel.retrain)
    check(ev.observation_noise <= 1 and ev.action_noise <= 1, "eval.observation_noise/action_noise", "values in [0, 1]",
          (ev.observation_noise, ev.action_noise))
    axes_from_config(cfg.protocol.candidates)
    seeds = cfg.seeds if cfg.seeds is not None else cfg.budget.seeds
    check(len(seeds) > 0 and len(set(seeds)) == len(seeds), "seeds", "a non-empty list of distinct integers", list(seeds))
