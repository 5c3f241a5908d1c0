"""Config slice → part: the dynamics model with its loss, the label generator, the BC policy, a logger.

The stages (:mod:`ccil_rl.run.stages`) call these; a script that wants one part of the pipeline builds it here
from the same config the command line uses.
"""
from __future__ import annotations

import importlib.util
from pathlib import Path

import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase
from torchrl.modules import Actor
from torchrl.record.loggers import Logger, get_logger

from ccil_rl.errors import ConfigError
from ccil_rl.labels.labeler import CorrectiveLabeler, residual_from_next_state
from ccil_rl.modules.dynamics import ResidualDynamics, make_dynamics_module
from ccil_rl.modules.lipschitz import SpectralProjection
from ccil_rl.modules.policy import make_bc_policy
from ccil_rl.objectives.continuity import make_continuity
from ccil_rl.objectives.dynamics import DynamicsLoss
from ccil_rl.tasks import TaskSpec


def make_dynamics_training(
    train: TensorDictBase, dcfg: DictConfig
) -> tuple[ResidualDynamics, DynamicsLoss, SpectralProjection | None]:
    """The model of ``dcfg`` (normalised on ``train``), its :class:`DynamicsLoss` with the continuity option of
    ``dcfg.continuity`` and the option's hook to apply after every optimiser step (the spectral projection), if any."""
    obs_dim, act_dim = train["observation"].shape[-1], train["action"].shape[-1]
    model = ResidualDynamics(obs_dim, act_dim, tuple(dcfg.hidden), dcfg.activation,
                             obs_std_eps=dcfg.obs_std_eps).fit_normalization(train)
    continuity = make_continuity(dcfg.continuity)
    loss = DynamicsLoss(make_dynamics_module(model), continuity=continuity)
    return model, loss, continuity.projection(model)


def make_labeler(lcfg: DictConfig, task: TaskSpec, model: ResidualDynamics | None, seed: int,
                 error_transitions: int | None = None, progress: bool = False) -> CorrectiveLabeler:
    """The :class:`CorrectiveLabeler` of ``lcfg`` on the learned ``model`` or, with ``labels.dynamics=true``, on
    the task's true one-step map; ``label_error`` at ``error_transitions`` sampled transitions (None: all)."""
    if lcfg.dynamics == "true":
        if task.true_dynamics is None:
            raise ValueError(f"labels.dynamics=true needs a task with true dynamics; {task.name} has none")
        residual = residual_from_next_state(task.true_dynamics)
    else:
        residual = model
    return CorrectiveLabeler(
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
        error_transitions=error_transitions,
        seed=seed,
        progress=progress,
    )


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


_LOGGER_PACKAGES = {"tensorboard": "tensorboard", "wandb": "wandb"}


def check_logger_backend(backend: str) -> None:
    """Fail early, in one line, when the chosen logger's package is not installed."""
    package = _LOGGER_PACKAGES.get(backend)
    if package is not None and importlib.util.find_spec(package) is None:
        raise ConfigError(f"logger.backend: '{backend}' needs the {package} package (pip install {package}), or use csv")


def make_logger(cfg: DictConfig, run_dir: Path, seed: int, name: str) -> Logger | None:
    """The learning-curve logger of one training run (``<run dir>/logs/seed<N>_<name>``), or None."""
    if cfg.logger.backend == "none":
        return None
    return get_logger(cfg.logger.backend, logger_name=str(run_dir / "logs"), experiment_name=f"seed{seed}_{name}")
