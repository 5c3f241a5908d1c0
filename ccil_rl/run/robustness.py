"""The robustness stage of a seed (``robustness.enabled=true``): label-action errors, the return under growing
observation and action perturbations and kicks, and the Theorem 4.2/4.3 certificates of the labels."""
from __future__ import annotations

import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase

from ccil_rl.blocked_evaluation import Block, evaluate_blocks
from ccil_rl.modules.dynamics import ResidualDynamics
from ccil_rl.robustness import (LABEL_ACTION_CAVEAT, UNPERTURBED, label_action_error, label_certificates,
                                perturbation_sweep, sweep_conditions)
from ccil_rl.run.stages import episode_steps
from ccil_rl.run.timing import StageTimer
from ccil_rl.tasks import TaskSpec


def measure_robustness(
    cfg: DictConfig, task: TaskSpec, policies: dict[str, torch.nn.Module], labels: TensorDictBase | None,
    model: ResidualDynamics | None, demos: TensorDictBase, eval_seed: int, timer: StageTimer | None = None,
) -> tuple[dict, dict | None]:
    """The robustness figures of one seed and its labels' certificate (None where it cannot be checked).

    ``timer`` receives the parts' seconds: ``label_action_error``, ``perturbation`` (every method's sweep, all
    kinds and levels in one blocked evaluation), ``certificate_simulator`` (every call of the true dynamics or
    the simulator, finite differences included) and ``certificate`` (the whole check)."""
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
                              differentiable=task.true_dynamics is not None,
                              max_labels=cfg.budget.get("max_certificate_labels"))  # .get: absent from older configs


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
    with timer("perturbation"):
        sweeps = perturbation_sweeps(cfg, task, policies, eval_seed, levels)
    figures = {"label_action_error": errors, "label_action_error_caveat": LABEL_ACTION_CAVEAT, "perturbation": sweeps}
    if "kick" in levels:
        figures["kicks_per_row"] = True  # kicks at each row's own step; earlier records lack it (docs/results.md)
    return figures


def perturbation_sweeps(cfg: DictConfig, task: TaskSpec, policies: dict[str, torch.nn.Module], eval_seed: int,
                        levels: dict[str, list[float]]) -> dict[str, dict]:
    """Every method's :func:`~ccil_rl.robustness.perturbation_sweep` of ``levels``: ``robustness.episodes``
    episodes per level, observation or action noise of its size or a velocity kick of its size halfway through,
    all methods and levels as the blocks of one blocked evaluation."""
    steps = episode_steps(cfg, task)
    conditions = sweep_conditions(levels)
    blocks = [_block(policy, kind, size, steps) for policy in policies.values() for kind, size in conditions]
    figures = iter(evaluate_blocks(task, blocks, episodes=cfg.robustness.episodes, max_steps=steps, seed=eval_seed))
    sweeps = {}
    for method in policies:
        measured = {condition: next(figures) for condition in conditions}
        sweeps[method] = perturbation_sweep(lambda kind, size: measured[(kind, size) if size else UNPERTURBED], levels)
    return sweeps


def _block(policy: torch.nn.Module, kind: str, size: float, steps: int) -> Block:
    if kind == "kick":
        return Block(policy, kick=size, kick_at_step=max(1, steps // 2))
    return Block(policy, observation_noise=size if kind == "observation" else 0.0,
                 action_noise=size if kind == "action" else 0.0)
