"""Choosing the dynamics model by the theorems' error bounds (appendix D.3), on training/validation data only.

Candidates: the sampling-penalty grid ``L̄ × λ × σ`` (by default the appendix's 4 × 2 × 3 = 24 models) plus
an unconstrained reference. For each, ε is the mean validation prediction error and L the largest local
Lipschitz constant ``‖∂f̂/∂s‖₂`` measured on training states; the chosen model minimises

* BackTrack (Theorem 4.2): ``ε + 2·L·‖C‖`` with ``C`` the mean of ``s*_{t+1} − s*_t`` over the training data;
* DisturbedAction (Theorem 4.3): ``0.001·L + (1 + L)·ε``.

No evaluation return is looked at. The paper reads L off the constraint (``L = L̄²``); we record that too but
rank by the measured L, because a soft penalty does not guarantee its target.
"""
from __future__ import annotations

import itertools
from dataclasses import replace
from typing import Callable

from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase

from ccil_rl.modules.dynamics import ResidualDynamics
from ccil_rl.objectives.continuity import NoContinuity, SamplingPenalty, continuity_node, make_continuity


def error_bound(label_mode: str, epsilon: float, lipschitz: float, c_norm: float) -> float:
    """The label-error bound of Theorem 4.2 (``backtrack``) or 4.3 (``disturbed_action``)."""
    if label_mode == "backtrack":
        return epsilon + 2.0 * lipschitz * c_norm
    if label_mode == "disturbed_action":
        return 0.001 * lipschitz + (1.0 + lipschitz) * epsilon
    raise ValueError(f"unknown label mode '{label_mode}'")


def candidate_configs(dcfg: DictConfig) -> list[tuple[dict, DictConfig]]:
    """``(description, dynamics config)`` of every candidate of ``dcfg.selection``: the unconstrained model and the
    :class:`SamplingPenalty` grid (its other settings those of ``dcfg.continuity`` if that is a sampling
    penalty, else the defaults). The descriptions keep the flat names ``continuity, lipschitz, penalty_weight,
    sampling_sigma`` of the records of ``results.json``'s ``dynamics_selection``."""
    scfg = dcfg.selection
    base = OmegaConf.to_container(dcfg, resolve=True)
    base.pop("selection")
    current = make_continuity(base["continuity"])
    sampling = current if isinstance(current, SamplingPenalty) else SamplingPenalty()
    candidates = []
    if scfg.include_unconstrained:
        candidates.append(({"continuity": "none"},
                           OmegaConf.create({**base, "continuity": continuity_node(NoContinuity())})))
    for lip, weight, sigma in itertools.product(scfg.lipschitz, scfg.penalty_weight, scfg.sampling_sigma):
        params = {"continuity": "sampling", "lipschitz": float(lip), "penalty_weight": float(weight),
                  "sampling_sigma": float(sigma)}
        option = replace(sampling, lipschitz=float(lip), weight=float(weight), sigma=float(sigma))
        candidates.append((params, OmegaConf.create({**base, "continuity": continuity_node(option)})))
    return candidates


def select_dynamics(
    train: TensorDictBase,
    validation: TensorDictBase,
    dcfg: DictConfig,
    label_mode: str,
    fit: Callable[[DictConfig, int], tuple[ResidualDynamics, dict]],
    say: Callable[[str], None] = lambda msg: None,
) -> tuple[ResidualDynamics, dict, dict]:
    """Train every candidate with ``fit(config, index)``; return the chosen model, its figures and the record.

    The record (``results.json``'s ``dynamics_selection``) lists every candidate with ε, L, the paper's
    ``L̄²``, the bound and whether it was chosen.
    """
    c_norm = float((train["next", "observation"] - train["observation"]).mean(0).norm())
    candidates, models = [], []
    configs = candidate_configs(dcfg)
    for index, (params, cfg) in enumerate(configs):
        say(f"dynamics candidate {index + 1}/{len(configs)}: {params}")
        model, figures = fit(cfg, index)
        epsilon, lipschitz = figures["validation_error_mean"], figures["local_lipschitz_max"]
        candidates.append({
            **params,
            "validation_error": epsilon,
            "lipschitz_measured": lipschitz,
            "lipschitz_target": params["lipschitz"] ** 2 if "lipschitz" in params else None,
            "bound": error_bound(label_mode, epsilon, lipschitz, c_norm),
            "figures": figures,
        })
        models.append(model)
    best = min(range(len(candidates)), key=lambda i: candidates[i]["bound"])
    for i, cand in enumerate(candidates):
        cand["chosen"] = i == best
    record = {
        "criterion": "eps + 2 L |C|" if label_mode == "backtrack" else "0.001 L + (1 + L) eps",
        "label_mode": label_mode,
        "c_norm": c_norm,
        "lipschitz": "max of the local ||df/ds||_2 on training states",
        "chosen": best,
        "candidates": candidates,
    }
    return models[best], candidates[best]["figures"], record
