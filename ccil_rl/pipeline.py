"""The CCIL pipeline for one task over several seeds: demos → dynamics → labels → policies → evaluation.

Each stage is a function that a script can call on its own; :func:`run` chains them, writes one JSON per
finished seed and ``results.json``.

Resuming: everything a seed computes lives under ``RUN_DIR/cache/<config hash>-<demos fingerprint>/seed<N>/``
until the seed is finished — Trainer checkpoints of the dynamics models and policies (every 1,000 steps and at
the end), the labels, each evaluation — so a run killed at any point and started again with the same
command continues from there and writes the same ``results.json``; a changed config gets another key and
never sees a stale artefact. Jobs that share a run directory take a file lock per seed.
"""
from __future__ import annotations

import hashlib
import importlib.util
import json
import math
import platform
import shutil
import sys
import tempfile
import time
import warnings
from collections import defaultdict
from pathlib import Path
from typing import Any, Callable

import torch
import torchrl
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDict, TensorDictBase
from torchrl.modules import Actor
from torchrl.objectives import BCLoss
from torchrl.record.loggers import Logger, get_logger

from ccil_rl.artifacts import file_lock, load_tensors, read_json, save_tensors, write_json
from ccil_rl.config import METHODS, validate_config
from ccil_rl.errors import ConfigError
from ccil_rl.data.buffers import BC_KEYS, DYNAMICS_KEYS, make_buffer, make_mixed_buffer
from ccil_rl.data.demos import (
    collect_demonstrations,
    fingerprint,
    load_demonstrations,
    save_demonstrations,
    select_episodes,
    split_episodes,
    validate_demonstrations,
)
from ccil_rl.evaluation import evaluate_policy
from ccil_rl.labels.labeler import CorrectiveLabeler, oracle_label_error, residual_from_next_state
from ccil_rl.modules.dynamics import ResidualDynamics, make_dynamics_module
from ccil_rl.modules.lipschitz import SpectralProjection
from ccil_rl.modules.policy import make_bc_policy
from ccil_rl.modules.slack import SlackNetwork
from ccil_rl.robustness import LABEL_ACTION_CAVEAT, label_action_error, label_certificates, perturbation_sweep
from ccil_rl.selection import candidate_configs, select_dynamics
from ccil_rl.video import record_video
from ccil_rl.objectives.dynamics import DynamicsLoss
from ccil_rl.stats import paired_permutation_test, summarize
from ccil_rl.data.loaders import load_d4rl, load_minari, load_release_pickle
from ccil_rl.datasets import paper_data_path
from ccil_rl.tasks import TASKS, TaskSpec, get_task
from ccil_rl.training import STEPS_PER_ITERATION, make_offline_trainer, subnormals_flushed
from ccil_rl.transforms import StateKick, StateNoise

RESULTS_VERSION = 1
# config fields that do not change results
_NON_RESULT_FIELDS = ("progress", "resume", "seeds", "logger", "threads", "video", "checkpoint_every")
# fields added after runs were cached, with the value that reproduces the behaviour from before they existed:
# left out of the hash at that value, so finished seeds of earlier runs stay valid
_LATER_FIELDS = {("policy", "obs_std_eps"): 0.0}


# ---------------------------------------------------------------------------------------------- demos
def episode_steps(cfg: DictConfig, task: TaskSpec) -> int:
    """Steps per demonstration and evaluation episode: the task's horizon, capped by the budget."""
    cap = cfg.budget.get("max_episode_steps")  # absent from results written before the field existed
    return min(task.horizon, cap) if cap else task.horizon


def prepare_demonstrations(cfg: DictConfig, task: TaskSpec) -> TensorDictBase:
    """The expert demonstrations: collected with the task's expert, or loaded from ``data.path``."""
    count = cfg.task.demos or task.num_demos
    if cfg.budget.demos is not None:
        count = min(count, cfg.budget.demos)
    if cfg.data.source in ("release_pickle", "minari", "d4rl"):
        loaded = {
            "release_pickle": lambda: load_release_pickle(cfg.data.path),
            "minari": lambda: load_minari(cfg.data.dataset_id, num_episodes=count),
            "d4rl": lambda: load_d4rl(cfg.data.dataset_id, num_episodes=count, root=cfg.data.root),
        }[cfg.data.source]()
        validate_demonstrations(
            loaded, obs_dim=task.obs_dim, action_dim=task.action_dim,
            action_low=task.action_low, action_high=task.action_high, source=f"data.source={cfg.data.source}",
        )
        return select_episodes(loaded, min(count, int(loaded["episode"].unique().numel())))
    if cfg.data.source in ("npz", "d4rl_paper"):
        path = cfg.data.path if cfg.data.source == "npz" else paper_data_path(task.name)
        demos = load_demonstrations(path)
        validate_demonstrations(
            demos, obs_dim=task.obs_dim, action_dim=task.action_dim,
            action_low=task.action_low, action_high=task.action_high, source="data.path" if cfg.data.source == "npz" else f"data.source=d4rl_paper ({path})",
        )
        return select_episodes(demos, min(count, int(demos["episode"].unique().numel())))
    env = task.make_env(count, cfg.data.seed)
    demos = collect_demonstrations(env, task.make_expert(), count, episode_steps(cfg, task),
                                   success_fn=task.success_fn, only_successful=task.successful_demos_only)
    env.close()
    return validate_demonstrations(demos, obs_dim=task.obs_dim, action_dim=task.action_dim)


# ------------------------------------------------------------------------------------------- dynamics
def make_dynamics_training(
    train: TensorDictBase, dcfg: DictConfig
) -> tuple[ResidualDynamics, DynamicsLoss, SpectralProjection | None]:
    """The model of ``dcfg`` (normalised on ``train``), its :class:`DynamicsLoss` and, for the spectral option,
    the projection to apply after every optimiser step."""
    obs_dim, act_dim = train["observation"].shape[-1], train["action"].shape[-1]
    model = ResidualDynamics(obs_dim, act_dim, tuple(dcfg.hidden), dcfg.activation).fit_normalization(train)
    slack = SlackNetwork(obs_dim) if dcfg.continuity == "slack" else None
    loss = DynamicsLoss(
        make_dynamics_module(model),
        continuity=dcfg.continuity,
        lipschitz=dcfg.lipschitz,
        penalty_weight=dcfg.penalty_weight,
        sampling_sigma=dcfg.sampling_sigma,
        num_samples=dcfg.num_samples,
        power_iterations=dcfg.power_iterations,
        penalty_fraction=dcfg.penalty_fraction,
        slack_network=slack,
        slack_cost=dcfg.slack_cost,
        slack_penalty=dcfg.slack_penalty,
    )
    projection = SpectralProjection(model.net, dcfg.spectral_cap) if dcfg.continuity == "spectral" else None
    return model, loss, projection


def train_dynamics(
    train: TensorDictBase,
    validation: TensorDictBase,
    dcfg: DictConfig,
    *,
    seed: int,
    max_steps: int | None = None,
    logger: Logger | None = None,
    progress: bool = True,
    checkpoint_dir: Path | None = None,
    checkpoint_every: int = 1000,
) -> tuple[ResidualDynamics, dict]:
    """Fit a :class:`ResidualDynamics` with :class:`DynamicsLoss` through a TorchRL Trainer; return it and
    its figures (validation error ε in raw units, Lipschitz bound and local Jacobian norms)."""
    torch.manual_seed(seed)
    model, loss, projection = make_dynamics_training(train, dcfg)
    steps = _optim_steps(dcfg.epochs, train.shape[0], dcfg.batch_size, max_steps)
    trainer = make_offline_trainer(
        loss,
        make_buffer(train, keys=DYNAMICS_KEYS),
        optim_steps=steps,
        batch_size=dcfg.batch_size,
        lr=dcfg.lr,
        weight_decay=dcfg.weight_decay,
        logger=logger,
        progress_bar=progress,
        post_optim=projection,
        checkpoint_dir=checkpoint_dir,
        checkpoint_interval=_checkpoint_interval(checkpoint_every),
        stage="dynamics training",
    )
    trainer.train()
    if projection is not None:
        projection.exact()
    figures = dynamics_figures(model, train, validation, steps, dcfg)
    if dcfg.continuity == "slack":
        figures["slack_kept_fraction"] = loss.kept_fraction(train)  # share of training transitions w(s) keeps
    return model, figures


@torch.no_grad()
def dynamics_figures(
    model: ResidualDynamics, train: TensorDictBase, validation: TensorDictBase, steps: int, dcfg: DictConfig
) -> dict:
    def errors(td):
        pred = model(td["observation"], td["action"])
        return (pred - td["next", "observation"]).norm(dim=-1)

    val_err, train_err = errors(validation), errors(train)
    probe = train[torch.randperm(train.shape[0], generator=torch.Generator().manual_seed(0))[:2000]]
    local = model.state_jacobian_norm(probe["observation"], probe["action"], iterations=10)
    n_layers = len([m for m in model.net.modules() if isinstance(m, torch.nn.Linear)])
    return {
        "continuity": dcfg.continuity,
        "optim_steps": steps,
        "train_error_mean": float(train_err.mean()),
        "validation_error_mean": float(val_err.mean()),
        "validation_error_p95": float(val_err.quantile(0.95)),
        "network_lipschitz_bound": model.network_lipschitz_bound(),
        "spectral_cap_bound": float(dcfg.spectral_cap) ** n_layers if dcfg.continuity == "spectral" else None,
        "local_lipschitz_mean": float(local.mean()),
        "local_lipschitz_max": float(local.max()),
    }


def _checkpoint_interval(every_steps: int) -> int:
    """Trainer iterations between checkpoints (the Trainer saves when *more* than this many have passed)."""
    return max(1, every_steps // STEPS_PER_ITERATION) - 1


def _optim_steps(epochs: float, n: int, batch_size: int, cap: int | None) -> int:
    steps = max(1, math.ceil(epochs * n / batch_size))
    return min(steps, cap) if cap is not None else steps


# --------------------------------------------------------------------------------------------- labels
def generate_labels(
    demos: TensorDictBase,
    lcfg: DictConfig,
    task: TaskSpec,
    *,
    model: ResidualDynamics | None,
    seed: int,
) -> tuple[TensorDictBase, dict]:
    """Corrective labels for every expert transition, and their counts and error figures."""
    if lcfg.dynamics == "true":
        if task.true_dynamics is None:
            raise ValueError(f"labels.dynamics=true needs a task with true dynamics; {task.name} has none")
        residual = residual_from_next_state(task.true_dynamics)
    else:
        residual = model
    labeler = CorrectiveLabeler(
        residual,
        mode=lcfg.mode,
        solver=lcfg.solver,
        init=lcfg.init,
        num_draws=lcfg.num_draws,
        action_noise=lcfg.action_noise,
        tolerance=lcfg.tolerance,
        max_iterations=lcfg.max_iterations,
        max_distance=lcfg.max_distance,
        error_quantile=lcfg.error_quantile,
        action_low=task.action_low,
        action_high=task.action_high,
        seed=seed,
    )
    labels = labeler(demos)
    accepted = labels["accepted"]
    stats: dict[str, Any] = {
        "generated": int(labels.shape[0]),
        "converged": int(labels["converged"].sum()),
        "accepted": int(accepted.sum()),
        "label_error_mean": float(labels["label_error"][accepted].mean()) if accepted.any() else None,
        "distance_mean": float(labels["distance"][accepted].mean()) if accepted.any() else None,
        "oracle_label_error_mean": None,
        "oracle_label_error_quantiles": None,
    }
    truth = task.true_dynamics or task.oracle_dynamics
    if truth is not None and accepted.any():
        oracle = oracle_label_error(labels[accepted], truth)
        oracle = oracle[torch.isfinite(oracle)]  # the oracle may not determine every row (clipped observations)
        stats["oracle_labels"] = int(oracle.numel())
        if oracle.numel():
            qs = torch.tensor([0.5, 0.9, 0.99, 1.0])
            stats["oracle_label_error_mean"] = float(oracle.mean())
            stats["oracle_label_error_quantiles"] = dict(zip(["p50", "p90", "p99", "max"], oracle.quantile(qs).tolist()))
    return labels, stats


# ------------------------------------------------------------------------------------------- policies
def make_policy(
    cfg: DictConfig, task: TaskSpec, observations: torch.Tensor, actions: torch.Tensor | None = None,
    weights: torch.Tensor | None = None,
) -> Actor:
    """The BC policy ``cfg.policy`` describes for ``task``, fitted to its training set: input standardisation
    on ``observations`` (rows weighted by ``weights``), output range on ``actions`` (the action box without)."""
    pcfg = cfg.policy
    return make_bc_policy(task.obs_dim, task.action_dim, task.action_low, task.action_high, hidden=tuple(pcfg.hidden),
                          activation=pcfg.activation, tanh_output=pcfg.tanh_output, obs_std_eps=pcfg.obs_std_eps,
                          observations=observations, actions=actions, weights=weights)


def policy_training_set(
    method: str, demos: TensorDictBase, labels: TensorDictBase | None, expert_fraction: float | None
) -> tuple[TensorDictBase, TensorDictBase | None, torch.Tensor | None, float]:
    """What ``method`` trains on: the expert data, the accepted labels (CCIL only), each row's sampling weight
    (None: uniform over the union) and the training set's size as the sampler sees it — ``n_expert + n_labels``
    for the plain union, ``n_expert / expert_fraction`` when every batch holds that share of expert rows (so an
    epoch is one pass over the expert data, as the release's ``balance`` repeats it)."""
    if method != "ccil":
        return demos, None, None, float(demos.shape[0])
    if labels is None:
        raise ValueError("ccil needs labels")
    accepted = labels[labels["accepted"]]
    n_expert, n_labels = demos.shape[0], accepted.shape[0]
    if n_labels == 0:
        return demos, None, None, float(n_expert)
    if expert_fraction is None:
        return demos, accepted, None, float(n_expert + n_labels)
    weights = torch.cat((torch.full((n_expert,), expert_fraction / n_expert),
                         torch.full((n_labels,), (1 - expert_fraction) / n_labels)))
    return demos, accepted, weights, n_expert / expert_fraction


def policy_steps(pcfg: DictConfig, n_expert: int, training_size: float, cap: int | None) -> int:
    """Optimiser steps of a policy: ``policy.epochs`` passes over its own training set (the release's rule) or,
    with ``policy.epochs_over=expert_data``, over the expert data (every method the same steps); capped by ``cap``."""
    size = training_size if pcfg.epochs_over == "training_set" else n_expert
    return _optim_steps(pcfg.epochs, size, pcfg.batch_size, cap)


def train_policy(
    method: str,
    demos: TensorDictBase,
    labels: TensorDictBase | None,
    cfg: DictConfig,
    task: TaskSpec,
    *,
    seed: int,
    logger: Logger | None = None,
    progress: bool = True,
    evaluation: Callable[[torch.nn.Module], dict] | None = None,
    checkpoint_dir: Path | None = None,
):
    """Train the BC policy of ``method`` (bc | noisebc | ccil); the methods differ only in their data."""
    pcfg = cfg.policy
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; expected one of {METHODS}")
    torch.manual_seed(seed)
    expert, generated, weights, size = policy_training_set(method, demos, labels, pcfg.expert_fraction)
    rows = expert if generated is None else torch.cat((expert.select(*BC_KEYS), generated.select(*BC_KEYS)))
    policy = make_policy(cfg, task, rows["observation"], rows["action"], weights)
    generators = ()
    if method == "noisebc":
        noise = StateNoise(cfg.noisebc.sigma, scale=expert["observation"].std(0), mode=cfg.noisebc.mode, seed=seed)
        buffer = make_buffer(expert, transform=noise)
        generators = (noise.generator,)
    else:
        buffer = make_buffer(expert)
        if generated is not None:
            buffer = make_mixed_buffer(buffer, generated, expert_fraction=pcfg.expert_fraction)
    steps = policy_steps(pcfg, demos.shape[0], size, cfg.budget.max_policy_steps)
    with warnings.catch_warnings():  # BCLoss warns about an annotation it does not declare itself
        warnings.filterwarnings("ignore", message=".*wasn't part of the annotations.*")
        bc_loss = BCLoss(policy, loss_function="mse")
    trainer = make_offline_trainer(
        bc_loss,
        buffer,
        optim_steps=steps,
        batch_size=pcfg.batch_size,
        lr=pcfg.lr,
        logger=logger,
        progress_bar=progress,
        evaluation=(lambda: evaluation(policy)) if evaluation is not None else None,
        # about five learning-curve probes per training run
        evaluation_interval=max(1, math.ceil(steps / STEPS_PER_ITERATION) // 5),
        checkpoint_dir=checkpoint_dir,
        checkpoint_interval=_checkpoint_interval(cfg.checkpoint_every),
        generators=generators,
        stage=f"{method} policy training",
    )
    trainer.train()
    return policy, steps


# ----------------------------------------------------------------------------------------- one seed
def run_seed(
    cfg: DictConfig, task: TaskSpec, demos: TensorDictBase, seed: int, run_dir: Path, cache: Path | None = None
) -> dict:
    """Everything for one seed: the expert reference, dynamics, labels, the policies and their scores.

    ``cache`` is this seed's directory of intermediate artefacts (see the module docstring); without one
    nothing is checkpointed.
    """
    timings: dict[str, float] = defaultdict(float)
    eval_seed = cfg.eval.seed_offset + seed
    episodes = cfg.budget.eval_episodes

    def evaluate(policy) -> dict:
        t = time.perf_counter()
        out = evaluate_policy(
            task.make_env, policy, episodes=episodes, max_steps=episode_steps(cfg, task), seed=eval_seed,
            success_fn=task.success_fn, final_success_fn=task.final_success_fn,
            observation_noise=cfg.eval.observation_noise, action_noise=cfg.eval.action_noise,
        )
        timings["evaluation"] += time.perf_counter() - t
        return out

    def cached_evaluation(name: str, make_policy: Callable[[], torch.nn.Module]) -> dict:
        path = cache / f"{name}_evaluation.json" if cache is not None else None
        scores = read_json(path) if path is not None else None
        if scores is None:
            scores = evaluate(make_policy())
            if path is not None:
                write_json(path, scores)
        return scores

    def checkpoint(name: str) -> Path | None:
        return cache / name if cache is not None else None

    def logger_for(name: str) -> Logger | None:
        if cfg.logger.backend == "none":
            return None
        return get_logger(cfg.logger.backend, logger_name=str(run_dir / "logs"), experiment_name=f"seed{seed}_{name}")

    say = (lambda msg: print(f"[{task.name} seed {seed}] {msg}", file=sys.stderr, flush=True)) if cfg.progress else (lambda msg: None)
    expert = None
    if cfg.data.evaluate_expert:
        say("evaluating the expert")
        expert = cached_evaluation("expert", task.make_expert)
    result: dict[str, Any] = {"seed": seed, "expert": expert, "methods": {}}
    labels, model = None, None
    if "ccil" in cfg.methods:
        if cfg.labels.dynamics == "learned":
            say(f"training the dynamics model ({cfg.dynamics.continuity})")
            t = time.perf_counter()
            train, validation = split_episodes(demos, cfg.data.validation_fraction, seed)
            sel = cfg.dynamics.selection

            def fit(dcfg: DictConfig, max_steps: int | None, name: str, logged: bool) -> tuple[ResidualDynamics, dict]:
                return train_dynamics(
                    train, validation, dcfg, seed=seed, max_steps=max_steps,
                    logger=logger_for("dynamics") if logged else None, progress=cfg.progress,
                    checkpoint_dir=checkpoint(name), checkpoint_every=cfg.checkpoint_every,
                )

            if sel.mode == "bound":
                caps = [c for c in (cfg.budget.max_dynamics_steps, sel.max_steps) if c]
                model, result["dynamics"], record = select_dynamics(
                    train, validation, cfg.dynamics, cfg.labels.mode,
                    lambda candidate, index: fit(candidate, min(caps) if caps else None, f"dynamics_candidate{index}", False),
                    say)
                record["retrained"] = bool(sel.retrain)
                result["dynamics_selection"] = record
            if sel.mode == "fixed" or sel.retrain:
                dcfg = cfg.dynamics
                if sel.mode == "bound":
                    say("retraining the chosen candidate with the budget's steps")
                    dcfg = candidate_configs(cfg.dynamics)[record["chosen"]][1]
                model, result["dynamics"] = fit(dcfg, cfg.budget.max_dynamics_steps, "dynamics", True)
            save_tensors(run_dir / f"seed{seed}_dynamics.pt", model.state_dict())
            timings["dynamics"] += time.perf_counter() - t
        say(f"generating {cfg.labels.mode} labels ({cfg.labels.solver})")
        t = time.perf_counter()
        labels, result["labels"] = cached_labels(demos, cfg.labels, task, model=model, seed=seed, cache=cache)
        timings["labels"] += time.perf_counter() - t
    validation_seed = 2 * cfg.eval.seed_offset + seed
    policies = {}
    for method in cfg.methods:
        say(f"training and evaluating {method}")
        t = time.perf_counter()
        policy, steps = train_policy(
            method, demos, labels, cfg, task, seed=seed, logger=logger_for(method), progress=cfg.progress,
            evaluation=(_validation_return(task, validation_seed, cfg.budget.validation_episodes, episode_steps(cfg, task))
                        if cfg.budget.validation_episodes else None),
            checkpoint_dir=checkpoint(f"{method}_policy"),
        )
        timings["policies"] += time.perf_counter() - t
        save_tensors(run_dir / f"seed{seed}_{method}.pt", policy.state_dict())
        scores = dict(cached_evaluation(method, lambda: policy))
        scores["optim_steps"] = steps
        result["methods"][method] = scores
        policies[method] = policy
        if cfg.video:
            record_video(task, policy, run_dir / "videos" / f"seed{seed}_{method}.gif", seed=eval_seed,
                         steps=episode_steps(cfg, task))
    if cfg.robustness.enabled:
        say("measuring robustness")
        t = time.perf_counter()
        result["robustness"], certificate = measure_robustness(cfg, task, policies, labels, model, demos, eval_seed)
        if certificate is not None:
            result["labels"]["certificate"] = certificate
        timings["robustness"] += time.perf_counter() - t
    result["timings_s"] = dict(timings)
    return result


def measure_robustness(
    cfg: DictConfig, task: TaskSpec, policies: dict[str, torch.nn.Module], labels: TensorDictBase | None,
    model: ResidualDynamics | None, demos: TensorDictBase, eval_seed: int,
) -> tuple[dict, dict | None]:
    """The robustness figures of one seed and its labels' certificate (None where it cannot be checked)."""
    return robustness_figures(cfg, task, policies, labels, eval_seed), certify_labels(cfg, task, labels, model, demos)


def certify_labels(cfg: DictConfig, task: TaskSpec, labels: TensorDictBase | None, model: ResidualDynamics | None,
                   demos: TensorDictBase) -> dict | None:
    """The Theorem 4.2/4.3 check of a seed's labels where the truth is reachable: the true dynamics, or a
    simulator set to each state (Lipschitz figures by finite differences); None elsewhere."""
    truth = task.true_dynamics or task.oracle_dynamics
    if labels is None or model is None or truth is None:
        return None
    return label_certificates(labels, demos, model, truth, mode=cfg.labels.mode, solver=cfg.labels.solver,
                              differentiable=task.true_dynamics is not None)


def certificate_fraction(label_rows: list[dict]) -> float | None:
    """Mean over seeds of the share of labels within their certificate (None when none was measured)."""
    return _mean([r["certificate"]["within_bound_fraction"] for r in label_rows if r.get("certificate")])


def robustness_figures(
    cfg: DictConfig, task: TaskSpec, policies: dict[str, torch.nn.Module], labels: TensorDictBase | None,
    eval_seed: int,
) -> dict:
    """Per method: the label-action error on the accepted labels and the return under growing perturbations."""
    rcfg = cfg.robustness

    steps = episode_steps(cfg, task)
    levels = {"observation": list(rcfg.levels), "action": list(rcfg.levels)}
    if task.kick_velocity is not None:
        levels["kick"] = list(rcfg.kick_levels)

    def evaluate(policy, kind: str, size: float) -> dict:
        kick = (StateKick(size, max(1, steps // 2), task.kick_velocity, seed=eval_seed),) if kind == "kick" else ()
        return evaluate_policy(
            task.make_env, policy, episodes=rcfg.episodes, max_steps=steps, seed=eval_seed, success_fn=task.success_fn,
            observation_noise=size if kind == "observation" else 0.0, action_noise=size if kind == "action" else 0.0,
            transforms=kick)

    def sweep(policy) -> dict:
        return perturbation_sweep(lambda kind, size: evaluate(policy, kind, size), levels)

    return {
        "label_action_error": ({m: label_action_error(p, labels) for m, p in policies.items()}
                               if labels is not None else None),
        "label_action_error_caveat": LABEL_ACTION_CAVEAT,
        "perturbation": {m: sweep(p) for m, p in policies.items()},
    }


def cached_labels(
    demos: TensorDictBase, lcfg: DictConfig, task: TaskSpec, *, model: ResidualDynamics | None, seed: int,
    cache: Path | None,
) -> tuple[TensorDictBase, dict]:
    """:func:`generate_labels`, stored in ``cache`` and read back from there on a resumed run."""
    stored = load_tensors(cache / "labels.pt") if cache is not None else None
    if stored is not None:
        return TensorDict(stored["labels"], batch_size=[stored["count"]]), stored["stats"]
    labels, stats = generate_labels(demos, lcfg, task, model=model, seed=seed)
    if cache is not None:
        save_tensors(cache / "labels.pt", {"labels": labels.to_dict(), "count": labels.shape[0], "stats": stats})
    return labels, stats


def _validation_return(task: TaskSpec, seed: int, episodes: int, max_steps: int) -> Callable[[torch.nn.Module], dict]:
    """Learning-curve probe on validation env seeds (disjoint from evaluation seeds); logged only."""

    def probe(policy) -> dict:
        out = evaluate_policy(task.make_env, policy, episodes=episodes, max_steps=max_steps, seed=seed,
                              success_fn=task.success_fn)
        return {"validation_return": out["return_mean"]}

    return probe


# ---------------------------------------------------------------------------------------- whole run
_LOGGER_PACKAGES = {"tensorboard": "tensorboard", "wandb": "wandb"}


def check_logger_backend(backend: str) -> None:
    """Fail early, in one line, when the chosen logger's package is not installed."""
    package = _LOGGER_PACKAGES.get(backend)
    if package is not None and importlib.util.find_spec(package) is None:
        raise ConfigError(f"logger.backend: '{backend}' needs the {package} package (pip install {package}), or use csv")


def run_key(cfg: DictConfig, demos: TensorDictBase) -> str:
    """``<config hash>-<demos fingerprint>``: what a finished seed's cache is keyed by."""
    return f"{config_hash(cfg)}-{fingerprint(demos)}"


def config_hash(cfg: DictConfig) -> str:
    container = OmegaConf.to_container(cfg, resolve=True)
    for key in _NON_RESULT_FIELDS:
        container.pop(key, None)
    for (group, key), earlier in _LATER_FIELDS.items():
        if container.get(group, {}).get(key, earlier) == earlier:
            container.get(group, {}).pop(key, None)
    return _short_hash(container)


def _short_hash(document: dict) -> str:
    """16 hex digits of the SHA-256 of a JSON document (keys sorted): a key for cached artefacts."""
    return hashlib.sha256(json.dumps(document, sort_keys=True).encode()).hexdigest()[:16]


def environment_info() -> dict:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {"torch": torch.__version__, "torchrl": torchrl.__version__, "cpu": cpu, "threads": torch.get_num_threads()}


def run_environment(per_seed: list[dict]) -> dict:
    """This machine's versions, plus the CPU each seed ran on where its file recorded it: seeds resumed or
    merged from other machines are valid samples but need not be bit-identical to a rerun here (float kernels differ)."""
    env = environment_info()
    recorded = {str(r["seed"]): r["environment"]["cpu"] for r in per_seed if "environment" in r}
    if recorded:
        env["seed_cpus"] = recorded
    return env


def run(cfg: DictConfig, run_dir: str | Path) -> dict:
    """Run the pipeline of ``cfg`` in ``run_dir``; return (and write) ``results.json``. Subnormal floats are
    flushed to zero while it runs (:func:`~ccil_rl.training.flush_denormals`) and the setting restored after."""
    with subnormals_flushed():
        return _run(cfg, run_dir)


def _run(cfg: DictConfig, run_dir: str | Path) -> dict:
    validate_config(cfg)
    task = get_task(cfg.task.name)
    if cfg.video and task.animate is None:
        raise ConfigError(f"video: no animation for task '{task.name}' (available for: "
                          f"{', '.join(sorted(n for n, t in TASKS.items() if t.animate is not None))})")
    if cfg.threads is not None:
        torch.set_num_threads(cfg.threads)
    run_dir = Path(run_dir)
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=run_dir, delete=True)
        probe.close()
    except OSError as err:
        raise ConfigError(f"hydra.run.dir: cannot write to '{run_dir}' ({err.strerror})") from None
    seeds = list(cfg.seeds if cfg.seeds is not None else cfg.budget.seeds)
    check_logger_backend(cfg.logger.backend)
    start = time.perf_counter()
    timings: dict[str, float] = defaultdict(float)

    t = time.perf_counter()
    with file_lock(run_dir / "cache" / "demos.lock"):
        demos = cached_demonstrations(cfg, task, run_dir / "cache")
        save_demonstrations(demos, run_dir / "demos.npz")
    timings["demos"] = time.perf_counter() - t
    # finished seeds are reused only for the same config and the very same demonstrations
    digest = run_key(cfg, demos)

    per_seed = []
    for seed in seeds:
        seed_file = run_dir / "seeds" / f"seed{seed}.json"
        cache = run_dir / "cache" / digest / f"seed{seed}"
        with file_lock(run_dir / "cache" / f"seed{seed}.lock"):
            cached = _load_cached_seed(seed_file, digest) if cfg.resume else None
            if cached is None:
                if not cfg.resume:
                    shutil.rmtree(cache, ignore_errors=True)
                cached = {"config_hash": digest, **run_seed(cfg, task, demos, seed, run_dir, cache),
                          "environment": environment_info()}
                write_json(seed_file, cached)
            _remove_seed_cache(cache)
        per_seed.append(cached)
    timings.update(gathered_timings(per_seed))  # the seeds' compute, reused ones included
    timings["total"] = time.perf_counter() - start  # this run's wall-clock: small when every seed was reused
    results = aggregate(cfg, task, seeds, per_seed, demos, dict(timings))
    write_json(run_dir / "results.json", results)
    return results


def _remove_seed_cache(cache: Path) -> None:
    """Drop a finished seed's intermediate artefacts (and the config's directory once it is empty)."""
    shutil.rmtree(cache, ignore_errors=True)
    try:
        cache.parent.rmdir()
    except OSError:
        pass  # other seeds of this config are still in progress, or it is already gone


def cached_demonstrations(cfg: DictConfig, task: TaskSpec, cache: Path) -> TensorDictBase:
    """:func:`prepare_demonstrations`; demonstrations collected from the expert are kept in ``cache`` under a
    key of the settings that produced them, so a restarted run does not collect them again."""
    if cfg.data.source != "expert":
        return prepare_demonstrations(cfg, task)  # a file or dataset: reading it again is cheap
    settings = {"task": OmegaConf.to_container(cfg.task, resolve=True), "data": OmegaConf.to_container(cfg.data, resolve=True),
                "demos": cfg.budget.demos, "steps": episode_steps(cfg, task)}
    path = cache / f"demos-{_short_hash(settings)}.npz"
    if cfg.resume and path.exists():
        return load_demonstrations(path)
    demos = prepare_demonstrations(cfg, task)
    save_demonstrations(demos, path)
    return demos


def stage_timings(per_seed: list[dict]) -> dict[str, float]:
    """Per-stage seconds summed over seeds (every stage present, 0 where it did not run), including seeds reused
    from earlier runs, so they measure the compute behind the results rather than this run's time."""
    timings = dict.fromkeys(("dynamics", "labels", "policies", "evaluation"), 0.0)
    for result in per_seed:
        for key, value in result["timings_s"].items():
            timings[key] = timings.get(key, 0.0) + value
    return timings


def gathered_timings(per_seed: list[dict]) -> dict[str, float]:
    """The seeds' stage seconds and their sum ``seeds_total``; ``total`` is ``seeds_total`` too, the right figure
    for results gathered without running anything (a run replaces it with its own wall-clock)."""
    timings = stage_timings(per_seed)
    timings["seeds_total"] = timings["total"] = sum(timings.values())
    return timings


def _load_cached_seed(path: Path, digest: str) -> dict | None:
    data = read_json(path)
    return data if data is not None and data.get("config_hash") == digest else None


def aggregate(cfg: DictConfig, task: TaskSpec, seeds: list[int], per_seed: list[dict], demos, timings) -> dict:
    """The ``results.json`` document (schema in DESIGN.md) from per-seed results."""
    expert_rows = [r["expert"] for r in per_seed if r["expert"] is not None]
    expert_returns = [r["return_mean"] for r in expert_rows]
    expert_success = [r["success_rate"] for r in expert_rows if r["success_rate"] is not None]
    methods = {}
    for method in cfg.methods:
        rows = [r["methods"][method] for r in per_seed]
        means = [row["return_mean"] for row in rows]
        success = [row["success_rate"] for row in rows]
        methods[method] = {
            "return_mean": float(sum(means) / len(means)),
            "return_std": summarize(means)["std"],
            "success_rate": None if success[0] is None else float(sum(success) / len(success)),
            **_rate_at_end(rows),
            "return_summary": summarize(means),
            "per_seed": [
                {"seed": r["seed"], "return_mean": row["return_mean"], "success_rate": row["success_rate"],
                 **_rate_at_end([row]), "episodes": row["episodes"], "optim_steps": row["optim_steps"]}
                for r, row in zip(per_seed, rows)
            ],
        }
    comparisons = {}
    if "ccil" in methods:
        for other in ("bc", "noisebc"):
            if other in methods:
                a = [p["return_mean"] for p in methods["ccil"]["per_seed"]]
                b = [p["return_mean"] for p in methods[other]["per_seed"]]
                comparisons[f"ccil_vs_{other}"] = {
                    "mean_difference": float(sum(x - y for x, y in zip(a, b)) / len(a)),
                    "wins": int(sum(x > y for x, y in zip(a, b))),
                    "seeds": len(a),
                    "p_value": paired_permutation_test(a, b),
                    "test": "paired sign-flip permutation test over seeds, two-sided",
                }
    label_rows = [r["labels"] for r in per_seed if "labels" in r]
    labels = {
        "generated": sum(r["generated"] for r in label_rows),
        "accepted": sum(r["accepted"] for r in label_rows),
        "label_error_mean": _mean([r["label_error_mean"] for r in label_rows]),
        "oracle_label_error_mean": _mean([r["oracle_label_error_mean"] for r in label_rows]),
        "per_seed": label_rows,
    } if label_rows else {"generated": 0, "accepted": 0, "label_error_mean": None, "oracle_label_error_mean": None}
    within = certificate_fraction(label_rows)
    if within is not None:
        labels["certificate_within_bound_fraction"] = within
    return {
        "version": RESULTS_VERSION,
        "task": task.name,
        "seeds": seeds,
        "budget": cfg.budget.name,
        "config": OmegaConf.to_container(cfg, resolve=True),
        "environment": run_environment(per_seed),
        "demonstrations": {"episodes": int(demos["episode"].unique().numel()), "transitions": int(demos.shape[0])},
        "expert": {"return_mean": _mean(expert_returns), "success_rate": _mean(expert_success), **_rate_at_end(expert_rows)},
        "methods": methods,
        "comparisons": comparisons,
        "labels": labels,
        "dynamics": [r["dynamics"] for r in per_seed if "dynamics" in r],
        "dynamics_selection": [{"seed": r["seed"], **r["dynamics_selection"]} for r in per_seed if "dynamics_selection" in r],
        "robustness": aggregate_robustness(per_seed),
        "timings_s": timings,
    }


def _rate_at_end(rows: list[dict]) -> dict:
    """``{"success_rate_at_end": mean}`` when every row measured it (tasks with a ``final_success_fn``), else ``{}``."""
    rates = [row.get("success_rate_at_end") for row in rows]
    return {"success_rate_at_end": float(sum(rates) / len(rates))} if rates and None not in rates else {}


def aggregate_robustness(per_seed: list[dict]) -> dict | None:
    """Means over seeds of the per-method robustness figures (None when robustness was not measured)."""
    rows = [r["robustness"] for r in per_seed if r.get("robustness")]
    if not rows:
        return None
    methods = list(rows[0]["perturbation"])
    out: dict[str, Any] = {"label_action_error": None, "label_action_error_caveat": rows[0]["label_action_error_caveat"]}
    if rows[0]["label_action_error"] is not None:
        out["label_action_error"] = {m: _mean([r["label_action_error"][m]["mean"] for r in rows]) for m in methods}
    first = rows[0]["perturbation"][methods[0]]
    out["perturbation"] = {m: {key: (values if key.endswith("_levels") else
                                     [float(sum(col) / len(col)) if None not in col else None
                                      for col in zip(*(r["perturbation"][m][key] for r in rows))])
                               for key, values in first.items()}
                           for m in methods}
    out["per_seed"] = [{"seed": r["seed"], **r["robustness"]} for r in per_seed if r.get("robustness")]
    return out


def _mean(values: list) -> float | None:
    values = [v for v in values if v is not None]
    return float(sum(values) / len(values)) if values else None


def format_table(results: dict) -> str:
    """The results as a small text table (return mean ± std over seeds, success rate)."""
    lines = [
        f"task {results['task']} · budget {results['budget']} · seeds {results['seeds']}",
        f"{'method':<10}{'return (mean ± std over seeds)':>34}{'success':>10}",
    ]
    exp = results["expert"]
    succ = lambda s: "-" if s is None else f"{100 * s:.1f}%"
    expert_cell = "not evaluated" if exp["return_mean"] is None else f"{exp['return_mean']:.2f}"
    lines.append(f"{'expert':<10}{expert_cell:>34}{succ(exp['success_rate']):>10}")
    for name, m in results["methods"].items():
        cell = f"{m['return_mean']:.2f} ± {m['return_std']:.2f}"
        lines.append(f"{name:<10}{cell:>34}{succ(m['success_rate']):>10}")
    for name, c in results["comparisons"].items():
        lines.append(f"{name}: mean difference {c['mean_difference']:+.2f}, wins {c['wins']}/{c['seeds']}, p = {c['p_value']:.3f}")
    lab = results["labels"]
    if lab["generated"]:
        oracle = lab["oracle_label_error_mean"]
        lines.append(
            f"labels: {lab['accepted']}/{lab['generated']} accepted"
            + (f", oracle label error {oracle:.2e}" if oracle is not None else "")
        )
    return "\n".join(lines)
