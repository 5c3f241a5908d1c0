"""Robustness of trained policies off the expert's states, and certificates of the corrective labels.

- :func:`label_action_error` (appendix C.3): how far a policy's action is from the corrective label's action at
  the generated states. A label is *one* corrective action per generated state, not every one, so a large
  discrepancy does not prove a policy wrong; it measures agreement with CCIL's corrections.
- :func:`perturbation_sweep`: mean return under growing observation and action perturbations (the release's
  mixing perturbation, :class:`~ccil_rl.transforms.EvalPerturbation`) and growing mid-episode velocity kicks
  (:class:`~ccil_rl.transforms.StateKick`).
- :func:`label_certificates` (Theorems 4.2 and 4.3): for each accepted label, the theorem's bound on the model's
  error at that label, computed from local figures at its expert point, checked against the error measured
  with the task's true dynamics. The Lipschitz constants are power-iteration estimates at the expert point,
  not certified over a neighbourhood; where the true dynamics are discontinuous near a label (the pendulum's
  wall), the local constants miss the jump and the bound can fail — the check reports how often. A simulator
  without gradients (MuJoCo reset to each state) gets its constants from central finite differences instead;
  contacts make it nonsmooth, so there the check is an observation, not a guarantee.
"""
from __future__ import annotations

from typing import Callable

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from ccil_rl.modules.dynamics import ResidualDynamics
from ccil_rl.modules.lipschitz import jacobian_spectral_norm

LABEL_ACTION_CAVEAT = ("labels hold one corrective action per generated state, not every corrective action; "
                       "the error measures agreement with CCIL's corrections, not correctness (appendix C.3)")
QUANTILES = {"p50": 0.5, "p90": 0.9, "p99": 0.99, "max": 1.0}

NextStateFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


def _distribution(values: torch.Tensor) -> dict:
    if values.numel() == 0:
        return {"mean": None, **dict.fromkeys(QUANTILES)}
    qs = values.float().quantile(torch.tensor(list(QUANTILES.values()))).tolist()
    return {"mean": float(values.mean()), **dict(zip(QUANTILES, qs))}


@torch.no_grad()
def label_action_error(policy: TensorDictModuleBase, labels: TensorDictBase) -> dict:
    """Distribution of ``‖π(s^G) − a^G‖`` over the accepted labels (appendix C.3)."""
    accepted = labels[labels["accepted"]]
    if accepted.shape[0] == 0:
        return {"labels": 0, **_distribution(torch.empty(0))}
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        out = policy(TensorDict({"observation": accepted["observation"]}, batch_size=accepted.shape))
    return {"labels": int(accepted.shape[0]), **_distribution((out["action"] - accepted["action"]).norm(dim=-1))}


def perturbation_sweep(evaluate: Callable[[str, float], dict], levels: dict[str, list[float]]) -> dict:
    """Mean return (and success rate) at each level of each kind of perturbation, one kind at a time.

    ``levels`` maps a kind (``observation``, ``action``, ``kick``) to its sizes; ``evaluate(kind, size)``
    evaluates the policy once under that perturbation. Size 0 is the same unperturbed evaluation for every
    kind, so it runs once and serves them all.
    """
    sweep: dict = {}
    unperturbed: list[dict] = []

    def measure(kind: str, size: float) -> dict:
        if size != 0:
            return evaluate(kind, size)
        if not unperturbed:
            unperturbed.append(evaluate(kind, size))
        return unperturbed[0]

    for kind, sizes in levels.items():
        rows = [measure(kind, size) for size in sizes]
        sweep[f"{kind}_levels"] = list(sizes)
        sweep[f"{kind}_return_mean"] = [r["return_mean"] for r in rows]
        sweep[f"{kind}_success_rate"] = [r["success_rate"] for r in rows]
    return sweep


UNPERTURBED = ("none", 0.0)


def sweep_conditions(levels: dict[str, list[float]]) -> list[tuple[str, float]]:
    """The distinct evaluations a :func:`perturbation_sweep` of ``levels`` makes: ``(kind, size)`` for every
    non-zero size, and :data:`UNPERTURBED` once for size 0, the level every kind shares."""
    conditions = [UNPERTURBED] if any(size == 0 for sizes in levels.values() for size in sizes) else []
    return list(dict.fromkeys(conditions + [(kind, float(size)) for kind, sizes in levels.items()
                                            for size in sizes if size != 0]))


def _local_norm(fn: Callable[[torch.Tensor], torch.Tensor], x: torch.Tensor, iterations: int) -> torch.Tensor:
    return jacobian_spectral_norm(fn, x, iterations=iterations, generator=torch.Generator().manual_seed(0))


def finite_difference_norm(fn: Callable[..., torch.Tensor], x: torch.Tensor, *fixed: torch.Tensor,
                           step: float = 1e-3, chunk: int = 1024) -> torch.Tensor:
    """Per-row ``‖∂fn(x, *fixed)/∂x‖₂`` from the central-difference Jacobian: ``fn`` needs no gradients (a
    simulator) and is called on all ``2·n`` perturbed copies of ``chunk`` rows at a time (``fixed`` repeated to
    match). NaN where ``fn`` does not determine a row."""
    if x.shape[0] > chunk:
        return torch.cat([finite_difference_norm(fn, x[i:i + chunk], *(f[i:i + chunk] for f in fixed), step=step, chunk=chunk)
                          for i in range(0, x.shape[0], chunk)])
    rows, n = x.shape
    offsets = step * torch.eye(n, dtype=x.dtype)
    probes = torch.cat([x[:, None, :] + offsets, x[:, None, :] - offsets], dim=1).reshape(rows * 2 * n, n)
    out = fn(probes, *(f.repeat_interleave(2 * n, dim=0) for f in fixed)).reshape(rows, 2, n, -1)
    jacobian = ((out[:, 0] - out[:, 1]) / (2 * step)).transpose(1, 2)  # rows × outputs × inputs
    norms = torch.full((rows,), float("nan"), dtype=jacobian.dtype)
    known = torch.isfinite(jacobian).flatten(1).all(dim=1)
    norms[known] = torch.linalg.matrix_norm(jacobian[known], ord=2)
    return norms


def label_certificates(
    labels: TensorDictBase,
    demos: TensorDictBase,
    model: ResidualDynamics,
    next_state: NextStateFn,
    *,
    mode: str,
    solver: str,
    iterations: int = 10,
    differentiable: bool = True,
    max_labels: int | None = None,
) -> dict:
    """Theorem 4.2 (BackTrack) or 4.3 (DisturbedAction) bounds for every accepted label, against the truth.

    Per label, with ``(s*, a*)`` its expert point, ``f`` the true and ``f̂`` the learned residual dynamics:

    - measured: ``‖f(s^G, a^G) − f̂(s^G, a^G)‖``, the model's error at the label (the theorems' left side);
    - BackTrack: ``ε + (K̂_s + K_s)·‖s^G − s*‖`` with ``ε = ‖f̂(s*, a*) − f(s*, a*)‖`` on that training
      transition; explicit labels are not exact roots, which the theorem does not cover, so their bound
      gets the extra ``K̂_s·‖s^G − s*‖`` that separates them from the root;
    - DisturbedAction: ``K_a·‖Δ‖ + (1 + K_s)·‖s^G − s*‖ + ε_opt`` with ``Δ = a^G − a*`` and ``ε_opt`` the
      label's root residual; the per-label ``‖s^G − s*‖`` replaces ``ε_rej``, which bounds it.

    ``K̂_s``, ``K_s``, ``K_a`` are local state / action Lipschitz figures of ``f̂`` and ``f`` at ``(s*, a*)``:
    by power iteration through autograd, or, with ``differentiable=False`` (``next_state`` is a simulator), by
    :func:`finite_difference_norm`. Labels whose truth ``next_state`` does not determine (NaN rows) are left
    out of the check and counted in ``undetermined``.

    With ``max_labels``, the check runs on that many accepted labels drawn uniformly without replacement (a fixed
    seed, so the same labels give the same sample): the within-bound fraction of ``n`` labels has a standard error
    of at most ``0.5 / √n`` (0.8 points at 4096), and the cost no longer grows with the demonstrations.
    ``accepted`` counts the labels the sample was drawn from.
    """
    accepted = labels[labels["accepted"]]
    population = accepted.shape[0]
    if max_labels is not None and population > max_labels:
        sample = torch.randperm(population, generator=torch.Generator().manual_seed(0))[:max_labels]
        accepted = accepted[sample.sort().values]
    if accepted.shape[0] == 0:
        return {"labels": 0, "undetermined": 0, "within_bound_fraction": None, "bound": _distribution(torch.empty(0)),
                "measured": _distribution(torch.empty(0))}
    # local figures once per expert point (DisturbedAction makes several labels per point)
    points, per_label = accepted["source_index"].unique(return_inverse=True)
    s_point, a_point = demos["observation"][points], demos["action"][points]
    s_star, a_star = s_point[per_label], a_point[per_label]
    s_g, a_g = accepted["observation"], accepted["action"]
    true_residual = lambda s, a: next_state(s, a) - s
    with torch.no_grad():
        measured = (true_residual(s_g, a_g) - model.residual(s_g, a_g)).norm(dim=-1)
        gap = (s_g - s_star).norm(dim=-1)
    def true_norm(fn: Callable[[torch.Tensor, torch.Tensor], torch.Tensor], x: torch.Tensor, fixed: torch.Tensor):
        """Per expert point ``‖∂fn(x, fixed)/∂x‖₂``, repeated for each of its labels."""
        if differentiable:
            return _local_norm(lambda v: fn(v, fixed), x, iterations)[per_label]
        return finite_difference_norm(fn, x, fixed)[per_label]

    k_true_state = true_norm(true_residual, s_point, a_point)
    if mode == "backtrack":
        with torch.no_grad():
            eps = (model.residual(s_point, a_point) - true_residual(s_point, a_point)).norm(dim=-1)[per_label]
        k_model = model.state_jacobian_norm(s_point, a_point, iterations=iterations)[per_label]
        extra = k_model * gap if solver == "explicit" else torch.zeros_like(gap)
        bound = eps + (k_model + k_true_state) * gap + extra
        figures = {"epsilon_mean": eps, "model_state_lipschitz_mean": k_model}
    else:
        k_true_action = true_norm(lambda a, s: true_residual(s, a), a_point, s_point)
        with torch.no_grad():
            root_residual = (s_g + model.residual(s_g, a_g) - accepted["target_observation"]).norm(dim=-1)
        delta = (a_g - a_star).norm(dim=-1)
        bound = k_true_action * delta + (1 + k_true_state) * gap + root_residual
        figures = {"true_action_lipschitz_mean": k_true_action, "delta_mean": delta,
                   "root_residual_mean": root_residual}
    known = torch.isfinite(measured) & torch.isfinite(bound)
    measured, bound = measured[known], bound[known]
    return {
        "theorem": "4.2" if mode == "backtrack" else "4.3",
        "labels": int(known.sum()),
        "accepted": population,
        "undetermined": int((~known).sum()),
        "within_bound_fraction": float((measured <= bound).float().mean()) if known.any() else None,
        "measured": _distribution(measured),
        "bound": _distribution(bound),
        "true_lipschitz_from": "autograd" if differentiable else "central finite differences of the simulator",
        **{key: _finite_mean(value, known)
           for key, value in {"distance_mean": gap, "true_state_lipschitz_mean": k_true_state, **figures}.items()},
    }


def _finite_mean(per_label: torch.Tensor, known: torch.Tensor) -> float | None:
    return float(per_label[known].mean()) if known.any() else None
