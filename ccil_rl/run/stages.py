"""The pipeline's stages for one seed: demonstrations → dynamics → labels → policies → evaluation.

Each stage takes its slice of the config and its inputs and returns its artefact and figures; a script can call
any one of them on its own. :mod:`ccil_rl.run.seed` chains them with caching.
"""
from __future__ import annotations

import math
import warnings
from functools import partial
from pathlib import Path
from typing import Any, Callable

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from torchrl.objectives import BCLoss
from torchrl.record.loggers import Logger

from ccil_rl.data.buffers import BC_KEYS, DYNAMICS_KEYS, make_buffer
from ccil_rl.data.demos import (
    collect_in_chunks,
    load_demonstrations,
    num_episodes,
    save_demonstrations,
    select_episodes,
    split_episodes,
    validate_demonstrations,
)
from ccil_rl.blocked_evaluation import Block, evaluate_blocks
from ccil_rl.data import memory
from ccil_rl.data.loaders import check_minari_spaces, load_d4rl, load_minari, load_release_pickle
from ccil_rl.datasets import paper_data_path
from ccil_rl.errors import ConfigError
from ccil_rl.evaluation import evaluate_policy
from ccil_rl.labels.labeler import oracle_label_error, sampled_transitions
from ccil_rl.methods import BufferSettings, get_method, training_set
from ccil_rl.modules.dynamics import ResidualDynamics
from ccil_rl.objectives.continuity import continuity_figures
from ccil_rl.run.cache import SeedCache, short_hash
from ccil_rl.selection import candidate_configs, select_dynamics
from ccil_rl.run.factories import make_dynamics_training, make_labeler, make_policy
from ccil_rl.tasks import TaskSpec
from ccil_rl.training import STEPS_PER_ITERATION, make_offline_trainer


# ---------------------------------------------------------------------------------------------- demos
def episode_steps(cfg: DictConfig, task: TaskSpec) -> int:
    """Steps per demonstration and evaluation episode: the task's horizon, capped by the budget."""
    return task.episode_steps(cfg.budget.get("max_episode_steps"))  # .get: absent from older results


def demonstration_count(cfg: DictConfig, task: TaskSpec) -> int | None:
    """Episodes to use: ``task.demos``, else the task's count, capped by the budget; None: all the data hold."""
    count = cfg.task.demos or task.num_demos
    if cfg.budget.demos is not None:
        count = cfg.budget.demos if count is None else min(count, cfg.budget.demos)
    return count


def _bounds(task: TaskSpec) -> dict:
    return {"obs_dim": task.obs_dim, "action_dim": task.action_dim, "action_low": task.action_low,
            "action_high": task.action_high, "observation_low": task.observation_low,
            "observation_high": task.observation_high}


def prepare_demonstrations(cfg: DictConfig, task: TaskSpec) -> TensorDictBase:
    """The expert demonstrations: collected with the task's expert, or loaded from ``data.path``."""
    count = demonstration_count(cfg, task)
    if cfg.data.source in ("release_pickle", "minari", "d4rl"):
        if cfg.data.source == "minari":
            check_minari_spaces(cfg.data.dataset_id, root=cfg.data.root, **_bounds(task))
        loaded = {
            "release_pickle": lambda: load_release_pickle(cfg.data.path),
            "minari": lambda: load_minari(cfg.data.dataset_id, num_episodes=count, root=cfg.data.root),
            "d4rl": lambda: load_d4rl(cfg.data.dataset_id, num_episodes=count, root=cfg.data.root),
        }[cfg.data.source]()
        validate_demonstrations(loaded, **_bounds(task), source=f"data.source={cfg.data.source}")
        return select_episodes(loaded, min(count or num_episodes(loaded), num_episodes(loaded)))
    if cfg.data.source in ("npz", "d4rl_paper"):
        path = cfg.data.path if cfg.data.source == "npz" else paper_data_path(task.name)
        demos = load_demonstrations(path)
        validate_demonstrations(
            demos, **_bounds(task),
            source="data.path" if cfg.data.source == "npz" else f"data.source=d4rl_paper ({path})",
        )
        return select_episodes(demos, min(count or num_episodes(demos), num_episodes(demos)))
    if task.make_expert is None:
        raise ConfigError(f"data.source: task '{task.name}' has no expert to collect demonstrations with; give "
                          "data=npz data.path=FILE, data=minari data.dataset_id=ID (or task.expert=module:function)")
    if count is None:
        raise ConfigError(f"task.demos: task '{task.name}' has no demonstration count; give task.demos=N episodes "
                          "to collect with its expert")
    steps, chunk = episode_steps(cfg, task), cfg.data.chunk_episodes
    probe = task.make_env(1, cfg.data.seed)
    need = memory.collection_bytes(count, steps, memory.rollout_bytes_per_step(probe), memory.transition_bytes(probe), chunk)
    probe.close()
    memory.check_demonstrations_fit(count, steps, need, available=memory.available_memory())
    demos = collect_in_chunks(task.make_env, task.make_expert(), count, steps, seed=cfg.data.seed, chunk_episodes=chunk,
                              progress=cfg.progress, success_fn=task.success_fn, only_successful=task.successful_demos_only)
    return validate_demonstrations(demos, obs_dim=task.obs_dim, action_dim=task.action_dim)


def cached_demonstrations(cfg: DictConfig, task: TaskSpec, cache: Path) -> tuple[TensorDictBase, Path | None]:
    """:func:`prepare_demonstrations` and the file in ``cache`` that holds them (``None`` for a file or dataset):
    demonstrations collected from the expert are kept under a key of the settings that produced them, so a
    restarted run does not collect them again."""
    if cfg.data.source != "expert":
        return prepare_demonstrations(cfg, task), None  # a file or dataset: reading it again is cheap
    settings = {"task": OmegaConf.to_container(cfg.task, resolve=True), "data": OmegaConf.to_container(cfg.data, resolve=True),
                "demos": cfg.budget.demos, "steps": episode_steps(cfg, task)}
    path = cache / f"demos-{short_hash(settings)}.npz"
    if cfg.resume and path.exists():
        return load_demonstrations(path), path
    demos = prepare_demonstrations(cfg, task)
    save_demonstrations(demos, path)
    return demos, path


# ------------------------------------------------------------------------------------------- dynamics
def checkpoint_interval(every_steps: int) -> int:
    """Trainer iterations between checkpoints (the Trainer saves when *more* than this many have passed)."""
    return max(1, every_steps // STEPS_PER_ITERATION) - 1


def optim_steps(epochs: float, n: float, batch_size: int, cap: int | None) -> int:
    """``ceil(epochs · n / batch_size)`` optimiser steps (at least one), capped by ``cap``."""
    steps = max(1, math.ceil(epochs * n / batch_size))
    return min(steps, cap) if cap is not None else steps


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
    steps = optim_steps(dcfg.epochs, train.shape[0], dcfg.batch_size, max_steps)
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
        checkpoint_interval=checkpoint_interval(checkpoint_every),
        stage="dynamics training",
    )
    trainer.train()
    if projection is not None:
        projection.exact()
    figures = {**dynamics_figures(model, train, validation, steps, dcfg), **continuity_figures(loss, train)}
    return model, figures


@torch.no_grad()
def dynamics_figures(
    model: ResidualDynamics, train: TensorDictBase, validation: TensorDictBase, steps: int, dcfg: DictConfig
) -> dict:
    """Training and validation errors (raw units), the network's Lipschitz bound and local Jacobian norms (the
    continuity option's own figures: :func:`~ccil_rl.objectives.continuity.continuity_figures`)."""
    def errors(td):
        pred = model(td["observation"], td["action"])
        return (pred - td["next", "observation"]).norm(dim=-1)

    val_err, train_err = errors(validation), errors(train)
    probe = train[torch.randperm(train.shape[0], generator=torch.Generator().manual_seed(0))[:2000]]
    local = model.state_jacobian_norm(probe["observation"], probe["action"], iterations=10)
    return {
        "continuity": dcfg.continuity.name,
        "optim_steps": steps,
        "train_error_mean": float(train_err.mean()),
        "validation_error_mean": float(val_err.mean()),
        "validation_error_p95": float(val_err.quantile(0.95)),
        "network_lipschitz_bound": model.network_lipschitz_bound(),
        "local_lipschitz_mean": float(local.mean()),
        "local_lipschitz_max": float(local.max()),
    }


def learn_dynamics(
    cfg: DictConfig, demos: TensorDictBase, seed: int, cache: SeedCache, logger: Logger | None,
    say: Callable[[str], None],
) -> tuple[ResidualDynamics, dict, dict | None]:
    """The seed's dynamics model on its training episodes: the configured one, or with
    ``dynamics.selection.mode=bound`` the appendix D.3 candidate of smallest bound (retrained with the budget's
    steps if ``selection.retrain``). Returns the model, its figures and the selection record (None if fixed)."""
    train, validation = split_episodes(demos, cfg.data.validation_fraction, seed)
    sel, record = cfg.dynamics.selection, None
    fit = partial(train_dynamics, train, validation, seed=seed, progress=cfg.progress,
                  checkpoint_every=cfg.checkpoint_every)
    if sel.mode == "bound":
        caps = [c for c in (cfg.budget.max_dynamics_steps, sel.max_steps) if c]
        fit_candidate = partial(_fit_candidate, fit, min(caps) if caps else None, cache)
        model, figures, record = select_dynamics(train, validation, cfg.dynamics, cfg.labels.mode, fit_candidate, say)
        record["retrained"] = bool(sel.retrain)
    if sel.mode == "fixed" or sel.retrain:
        dcfg = cfg.dynamics
        if sel.mode == "bound":
            say("retraining the chosen candidate with the budget's steps")
            dcfg = candidate_configs(cfg.dynamics)[record["chosen"]][1]
        model, figures = fit(dcfg, max_steps=cfg.budget.max_dynamics_steps, logger=logger,
                             checkpoint_dir=cache.path("dynamics"))
    return model, figures, record


def _fit_candidate(fit: Callable[..., tuple[ResidualDynamics, dict]], max_steps: int | None, cache: SeedCache,
                   candidate: DictConfig, index: int) -> tuple[ResidualDynamics, dict]:
    return fit(candidate, max_steps=max_steps, checkpoint_dir=cache.path(f"dynamics_candidate{index}"))


# --------------------------------------------------------------------------------------------- labels
def _finite_mean(values: torch.Tensor) -> float | None:
    """The mean of the finite values (``label_error`` is NaN where it was not estimated); None without any."""
    finite = values[torch.isfinite(values)]
    return float(finite.mean()) if finite.numel() else None


def generate_labels(
    demos: TensorDictBase, lcfg: DictConfig, task: TaskSpec, *, model: ResidualDynamics | None, seed: int,
    error_transitions: int | None = None, progress: bool = False,
) -> tuple[TensorDictBase, dict]:
    """Corrective labels for every expert transition (or a uniform sample of ``labels.max_transitions`` of them,
    ``source_index`` still counting rows of ``demos``), and their counts and error figures; ``label_error`` is
    estimated at ``error_transitions`` sampled transitions (``budget.max_label_error_transitions``; None: all)."""
    sample = sampled_transitions(demos.shape[0], lcfg.get("max_transitions"), seed)  # .get: absent from older configs
    labeler = make_labeler(lcfg, task, model, seed, error_transitions, progress)
    labels = labeler(demos if sample is None else demos[sample])
    if sample is not None:
        labels["source_index"] = sample[labels["source_index"]]
    accepted = labels["accepted"]
    stats: dict[str, Any] = {
        "generated": int(labels.shape[0]),
        "converged": int(labels["converged"].sum()),
        "accepted": int(accepted.sum()),
        "label_error_mean": _finite_mean(labels["label_error"][accepted]),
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
def policy_steps(pcfg: DictConfig, n_expert: int, training_size: float, cap: int | None) -> int:
    """Optimiser steps of a policy: ``policy.epochs`` passes over its own training set (the release's rule) or,
    with ``policy.epochs_over=expert_data``, over the expert data (every method the same steps); capped by ``cap``."""
    size = training_size if pcfg.epochs_over == "training_set" else n_expert
    return optim_steps(pcfg.epochs, size, pcfg.batch_size, cap)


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
    """Train the BC policy of ``method`` (a name in :data:`~ccil_rl.methods.METHODS`); the methods differ only in
    their data. Returns the policy and its optimiser steps."""
    pcfg = cfg.policy
    spec = get_method(method)
    torch.manual_seed(seed)
    generated, weights, size = training_set(spec, demos, labels, pcfg.expert_fraction)
    rows = demos if generated is None else torch.cat((demos.select(*BC_KEYS), generated.select(*BC_KEYS)))
    if pcfg.obs_scaler_on == "expert_data":  # the demonstrations' coordinates, whatever the method trains on
        policy = make_policy(cfg, task, demos["observation"], rows["action"])
    else:
        policy = make_policy(cfg, task, rows["observation"], rows["action"], weights)
    settings = BufferSettings(pcfg.expert_fraction, cfg.noisebc.sigma, cfg.noisebc.mode, seed)
    buffer, generators = spec.make_buffer(demos, generated, settings)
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
        checkpoint_interval=checkpoint_interval(cfg.checkpoint_every),
        generators=generators,
        stage=f"{method} policy training",
    )
    trainer.train()
    return policy, steps


# ----------------------------------------------------------------------------------------- evaluation
def evaluate(cfg: DictConfig, task: TaskSpec, policy: torch.nn.Module, seed: int) -> dict:
    """Returns and success of ``policy`` on ``budget.eval_episodes`` episodes from env seed ``seed``, perturbed as
    ``cfg.eval`` says."""
    return evaluate_policy(
        task.make_env, policy, episodes=cfg.budget.eval_episodes, max_steps=episode_steps(cfg, task), seed=seed,
        success_fn=task.success_fn, final_success_fn=task.final_success_fn,
        observation_noise=cfg.eval.observation_noise, action_noise=cfg.eval.action_noise,
    )


def evaluate_methods(cfg: DictConfig, task: TaskSpec, policies: dict[str, torch.nn.Module], seed: int) -> dict[str, dict]:
    """:func:`evaluate` of every method's policy, the policies side by side as the blocks of one blocked evaluation
    (the same figures as one call each)."""
    blocks = [Block(policy, cfg.eval.observation_noise, cfg.eval.action_noise) for policy in policies.values()]
    figures = evaluate_blocks(task, blocks, episodes=cfg.budget.eval_episodes, max_steps=episode_steps(cfg, task),
                              seed=seed, final_success=True)
    return dict(zip(policies, figures))


def validation_return(task: TaskSpec, seed: int, episodes: int, max_steps: int, policy: torch.nn.Module) -> dict:
    """Learning-curve probe on validation env seeds (disjoint from evaluation seeds); logged only."""
    out = evaluate_policy(task.make_env, policy, episodes=episodes, max_steps=max_steps, seed=seed,
                          success_fn=task.success_fn)
    return {"validation_return": out["return_mean"]}


def validation_probe(cfg: DictConfig, task: TaskSpec, seed: int) -> Callable[[torch.nn.Module], dict] | None:
    """The learning-curve probe of a seed's policies (env seeds ``2·eval.seed_offset + seed``), or None."""
    if not cfg.budget.validation_episodes:
        return None
    return partial(validation_return, task, 2 * cfg.eval.seed_offset + seed, cfg.budget.validation_episodes,
                   episode_steps(cfg, task))
