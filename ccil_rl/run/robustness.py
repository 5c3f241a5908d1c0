"""The robustness stage of a seed (``robustness.enabled=true``): label-action errors, the return under growing
observation and action perturbations and kicks, and the Theorem 4.2/4.3 certificates of the labels."""
from __future__ import annotations

from functools import partial

import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase

from ccil_rl.evaluation import evaluate_policy
from ccil_rl.modules.dynamics import ResidualDynamics
from ccil_rl.robustness import LABEL_ACTION_CAVEAT, label_action_error, label_certificates, perturbation_sweep
from ccil_rl.run.stages import episode_steps
from ccil_rl.run.timing import StageTimer
from ccil_rl.tasks import TaskSpec
from ccil_rl.transforms import StateKick


def measure_robustness(
    cfg: DictConfig, task: TaskSpec, policies: dict[str, torch.nn.Module], labels: TensorDictBase | None,
    model: ResidualDynamics | None, demos: TensorDictBase, eval_seed: int, timer: StageTimer | None = None,
) -> tuple[dict, dict | None]:
    """The robustness figures of one seed and its labels' certificate (None where it cannot be checked).

    ``timer`` receives the parts' seconds: ``label_action_error``, ``perturbation_<kind>`` per kind,
    ``certificate_simulator`` (every call of the true dynamics or the simulator, finite differences included)
    and ``certificate`` (the whole check)."""
    timer = timer or StageTimer()
    figures = robustness_figures(cfg, task, policies, labels, eval_seed, timer)
    with timer("certificate"):
        certificate = certify_labels(cfg, task, labels, model, demos, timer)
    return figures, certificate


def certify_labels(cfg: DictConfig, task: TaskSpec, labels: TensorDictBase | None, model: ResidualDynamics | None,
                   demos: TensorDictBase, timer: StageTimer | None = None) -> dict | None:
    """The Theorem 4.2/4.3 check of a seed's labels where the truth is reachable: the true dynamics, or a
    simulator set to each state (Lipschitz figures by finite differences); None elsewhere."""
    truth = task.true_dynamics or task.oracle_dynamics
    if labels is None or model is None or truth is None:
        return None
    truth = (timer or StageTimer()).timed("certificate_simulator", truth)
    return label_certificates(labels, demos, model, truth, mode=cfg.labels.mode, solver=cfg.labels.solver,
                              differentiable=task.true_dynamics is not None)


def robustness_figures(
    cfg: DictConfig, task: TaskSpec, policies: dict[str, torch.nn.Module], labels: TensorDictBase | None,
    eval_seed: int, timer: StageTimer | None = None,
) -> dict:
    """Per method: the label-action error on the accepted labels and the return under growing perturbations."""
    timer = timer or StageTimer()
    levels = {"observation": list(cfg.robustness.levels), "action": list(cfg.robustness.levels)}
    if task.kick_velocity is not None:
        levels["kick"] = list(cfg.robustness.kick_levels)
    with timer("label_action_error"):
        errors = {m: label_action_error(p, labels) for m, p in policies.items()} if labels is not None else None
    return {
        "label_action_error": errors,
        "label_action_error_caveat": LABEL_ACTION_CAVEAT,
        "perturbation": {m: perturbation_sweep(partial(perturbed_return, cfg, task, p, eval_seed, timer), levels)
                         for m, p in policies.items()},
    }


def perturbed_return(cfg: DictConfig, task: TaskSpec, policy: torch.nn.Module, eval_seed: int, timer: StageTimer,
                     kind: str, size: float) -> dict:
    """``robustness.episodes`` evaluation episodes with one perturbation: observation or action noise of ``size``,
    or a velocity kick of ``size`` halfway through (seconds to ``timer`` as ``perturbation_<kind>``)."""
    with timer(f"perturbation_{kind}"):
        return _perturbed_return(cfg, task, policy, eval_seed, kind, size)


def _perturbed_return(cfg: DictConfig, task: TaskSpec, policy: torch.nn.Module, eval_seed: int, kind: str,
                      size: float) -> dict:
    steps = episode_steps(cfg, task)
    kick = (StateKick(size, max(1, steps // 2), task.kick_velocity, seed=eval_seed),) if kind == "kick" else ()
    return evaluate_policy(
        task.make_env, policy, episodes=cfg.robustness.episodes, max_steps=steps, seed=eval_seed,
        success_fn=task.success_fn, observation_noise=size if kind == "observation" else 0.0,
        action_noise=size if kind == "action" else 0.0, transforms=kick)
