"""``CorrectiveLabeler``: corrective labels by batched root finding (``ccil-method`` §3).

For each expert transition ``(s*_t, a*_t, s*_{t+1})``:

* **BackTrack** finds ``s^G`` with ``s^G + f(s^G, a*_t) = s*_t`` and labels it ``a*_t``;
* **DisturbedAction** draws ``Δ ~ N(0, δ²I)`` and finds ``s^G`` with ``s^G + f(s^G, a*_t + Δ) = s*_{t+1}``,
  labelled ``a*_t + Δ`` (several draws per point).

Solvers: ``explicit`` (one fixed-point step ``s^G = target − f(s_0, a)`` from a starting point ``s_0``),
``fixed_point`` (iterate that map to the exact root), ``newton`` (``J = I + ∂f/∂s``) and ``broyden`` (Newton's root
from one ``J`` a label, updated by rank one after each step). Implicit solvers drop
roots that do not converge to ``tolerance``. ``init`` names ``s_0``: ``target`` (the state the label must reach;
for DisturbedAction ``s^G = s*_{t+1} − f(s*_{t+1}, a*_t + Δ)``, the release's backward Euler) or ``expert_state``
(``s*_t``; for DisturbedAction ``s^G = s*_{t+1} − f(s*_t, a*_t + Δ)``, which with a small δ lands on ``s*_t`` plus
the model's error). For BackTrack the two coincide (``target = s*_t``): the release's ``backward_euler_fast``.

``f`` is the learned :class:`~ccil_rl.modules.dynamics.ResidualDynamics` or, in known-dynamics mode
(Algorithm 2), the task's true one-step map.

Each label carries ``distance = ‖s^G − s*_t‖`` and ``label_error = ‖J_f(s*_t, a*_t)‖₂ · ‖(s^G, a^G) − (s*_t, a*_t)‖``,
the model-based estimate of how far the label may be off (the IROS follow-up's filter). A label is
``accepted`` if its root converged, ``distance ≤ max_distance`` (Theorem 4.3's ε_rej) and, with
``error_quantile = q``, its ``label_error`` is within the q-quantile of the converged labels.
"""
from __future__ import annotations

from functools import partial
from typing import Callable

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tqdm import tqdm

from ccil_rl.labels.solvers import ResidualFn, solve_broyden, solve_fixed_point, solve_newton
from ccil_rl.modules.dynamics import ResidualDynamics
from ccil_rl.modules.lipschitz import jacobian_spectral_norm, power_iteration_norm

MODES = ("backtrack", "disturbed_action")
SOLVERS = ("explicit", "fixed_point", "newton", "broyden")
INITS = ("target", "expert_state")


def residual_from_next_state(next_state_fn: Callable[[torch.Tensor, torch.Tensor], torch.Tensor]) -> ResidualFn:
    """Turn a one-step map ``s' = F(s, a)`` into a residual ``f(s, a) = F(s, a) − s``."""
    return lambda state, action: next_state_fn(state, action) - state


class CorrectiveLabeler(TensorDictModuleBase):
    """Generate corrective labels from expert transitions, as a TensorDict module.

    Args:
        residual_fn: ``f(s, a)`` with ``s' = s + f(s, a)``, batched; a :class:`ResidualDynamics` is accepted.
        mode: ``backtrack`` or ``disturbed_action``.
        solver: ``explicit``, ``fixed_point``, ``newton`` or ``broyden`` (Newton's root at one Jacobian a label).
        init: where the solvers start: ``target`` or ``expert_state`` (see the module docstring).
        num_draws: DisturbedAction draws per expert transition.
        action_noise: δ, the std of DisturbedAction's action noise.
        tolerance: ε_opt, the root-residual norm under which an implicit root counts as converged.
        max_iterations: iterations of the implicit solvers.
        max_distance: ε_rej; labels farther than this from the expert state are rejected (None: no limit).
        error_quantile: keep only labels whose ``label_error`` is within this quantile (None: keep all).
        action_low, action_high: the action box; disturbed actions are clipped to it.
        chunk_size: labels solved per batch (bounds memory: the implicit solvers hold a ``d × d`` Jacobian a
            label). A batch holds ``chunk_size // num_draws`` transitions (at least one), so DisturbedAction's
            draws do not multiply it.
        power_iterations: power-iteration steps for the local Lipschitz figure of ``label_error``.
        estimate_error: compute ``label_error`` (the costliest part of explicit labels); when False it is
            NaN and ``error_quantile`` cannot be used.
        error_transitions: estimate ``label_error`` at a uniform sample of this many expert transitions only
            (drawn by a generator of ``seed`` apart from the label draws, so the labels are unchanged), NaN at the
            others: the mean figure within its sampling error at a fraction of the cost. None: every transition;
            ignored when ``error_quantile`` needs every label's figure.
        seed: seed of the action draws.
        progress: show a progress bar over the chunks (the exact root on millions of transitions takes an hour).

    Reads ``observation``, ``action``, ``("next", "observation")``; returns a *new* TensorDict of labels with
    ``observation``, ``action``, ``label_error``, ``distance``, ``accepted``, ``converged``,
    ``target_observation`` (the expert state the label should reach) and ``source_index``.

    Example:
        >>> labeler = CorrectiveLabeler(model, mode="backtrack", solver="newton")
        >>> labels = labeler(demos)
        >>> corrective = labels[labels["accepted"]]
    """

    in_keys = ["observation", "action", ("next", "observation")]
    out_keys = ["observation", "action", "label_error", "distance", "accepted", "converged", "target_observation", "source_index"]

    def __init__(
        self,
        residual_fn: ResidualFn | ResidualDynamics,
        *,
        mode: str = "backtrack",
        solver: str = "explicit",
        init: str = "target",
        num_draws: int = 1,
        action_noise: float = 1e-5,
        tolerance: float = 1e-5,
        max_iterations: int = 50,
        max_distance: float | None = None,
        error_quantile: float | None = None,
        action_low: torch.Tensor | float | None = None,
        action_high: torch.Tensor | float | None = None,
        chunk_size: int = 65536,
        power_iterations: int = 5,
        estimate_error: bool = True,
        error_transitions: int | None = None,
        seed: int = 0,
        progress: bool = False,
    ) -> None:
        super().__init__()
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        if solver not in SOLVERS:
            raise ValueError(f"solver must be one of {SOLVERS}, got {solver!r}")
        if init not in INITS:
            raise ValueError(f"init must be one of {INITS}, got {init!r}")
        if num_draws < 1:
            raise ValueError(f"num_draws must be at least 1, got {num_draws}")
        if error_quantile is not None and not 0.0 <= error_quantile <= 1.0:
            raise ValueError(f"error_quantile must be in [0, 1], got {error_quantile}")
        if error_quantile is not None and not estimate_error:
            raise ValueError("error_quantile filters on label_error, which needs estimate_error=True")
        if error_transitions is not None and error_transitions < 1:
            raise ValueError(f"error_transitions must be at least 1, got {error_transitions}")
        self.model = residual_fn if isinstance(residual_fn, ResidualDynamics) else None
        if self.model is not None:
            residual_fn = self.model.residual
        self.residual_fn = residual_fn
        self.mode, self.solver, self.init = mode, solver, init
        self.num_draws = draws_per_transition(mode, num_draws)
        self.action_noise = action_noise
        self.tolerance, self.max_iterations = tolerance, max_iterations
        self.max_distance, self.error_quantile = max_distance, error_quantile
        self.action_low = None if action_low is None else torch.as_tensor(action_low, dtype=torch.float32)
        self.action_high = None if action_high is None else torch.as_tensor(action_high, dtype=torch.float32)
        self.chunk_size = chunk_size
        self.power_iterations = power_iterations
        self.estimate_error = estimate_error
        self.error_transitions = None if error_quantile is not None else error_transitions
        self.seed, self.progress = seed, progress
        self.generator = torch.Generator().manual_seed(seed)

    def _clip_action(self, action: torch.Tensor) -> torch.Tensor:
        if self.action_low is not None:
            action = torch.maximum(action, self.action_low)
        if self.action_high is not None:
            action = torch.minimum(action, self.action_high)
        return action

    def _solve(self, init, action, target):
        """Label states and whether each one is a valid root (explicit labels: whether it is finite)."""
        if self.solver == "explicit":
            state = target - self.residual_fn(init, action)
            return state, torch.isfinite(state).all(-1)
        solve = solve_fixed_point
        if self.solver in ("newton", "broyden"):
            jacobian = None if self.model is None else self.model.state_jacobian
            solve = partial(solve_newton if self.solver == "newton" else solve_broyden, jacobian=jacobian)
        state, converged, _ = solve(
            self.residual_fn, init, action, target, tolerance=self.tolerance, max_iterations=self.max_iterations
        )
        return state, converged

    def _local_lipschitz(self, obs: torch.Tensor, act: torch.Tensor, probe: torch.Tensor) -> torch.Tensor:
        """``‖∂f̂/∂(s, a)‖₂`` at each expert point: from the model's own Jacobian products when there is a
        model, through ``torch.func`` for any other residual function."""
        if self.model is not None:
            _, products = self.model.linearize(obs, act)
            return power_iteration_norm(products, probe, iterations=self.power_iterations)
        joint = lambda x: self.residual_fn(x[..., : obs.shape[-1]], x[..., obs.shape[-1]:])
        return jacobian_spectral_norm(joint, torch.cat((obs, act), -1), iterations=self.power_iterations, init=probe)

    def _measured(self, n: int) -> torch.Tensor:
        """Which of ``n`` expert transitions get a ``label_error`` figure: all, none, or a seeded uniform sample."""
        if not self.estimate_error:
            return torch.zeros(n, dtype=torch.bool)
        chosen = sampled_transitions(n, self.error_transitions, self.seed)
        if chosen is None:
            return torch.ones(n, dtype=torch.bool)
        return torch.zeros(n, dtype=torch.bool).index_fill_(0, chosen, True)

    def _label_chunk(
        self, obs: torch.Tensor, act: torch.Tensor, nxt: torch.Tensor, noise: torch.Tensor, probe: torch.Tensor,
        measured: torch.Tensor,
    ) -> dict[str, torch.Tensor]:
        if self.mode == "backtrack":
            label_action, target, anchor_obs, anchor_act = act, obs, obs, act
        else:
            reps = self.num_draws
            anchor_obs, anchor_act = obs.repeat_interleave(reps, 0), act.repeat_interleave(reps, 0)
            label_action = self._clip_action(anchor_act + noise)
            target = nxt.repeat_interleave(reps, 0)
        state, converged = self._solve(target if self.init == "target" else anchor_obs, label_action, target)
        converged = converged & torch.isfinite(state).all(-1)
        state = torch.where(converged[..., None], state, anchor_obs)
        # the local Lipschitz figure depends on the expert point only: once per transition, not per draw
        local_l = torch.full(obs.shape[:-1], float("nan"))
        if measured.all():
            local_l = self._local_lipschitz(obs, act, probe)
        elif measured.any():
            local_l[measured] = self._local_lipschitz(obs[measured], act[measured], probe[measured])
        local_l = local_l.repeat_interleave(self.num_draws, 0)
        gap = torch.cat((state - anchor_obs, label_action - anchor_act), -1).norm(dim=-1)
        return {
            "observation": state,
            "action": label_action,
            "label_error": local_l * gap,
            "distance": (state - anchor_obs).norm(dim=-1),
            "converged": converged,
            "target_observation": target,
        }

    @torch.no_grad()
    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        obs = tensordict.get("observation").float()
        act = tensordict.get("action").float()
        nxt = tensordict.get(("next", "observation")).float()
        # every random draw is made up front, so labels do not depend on the chunking
        n, draws = obs.shape[0], self.num_draws
        noise = torch.randn((n * draws, act.shape[-1]), generator=self.generator) * self.action_noise
        probe = torch.randn((n, obs.shape[-1] + act.shape[-1]), generator=self.generator)
        measured = self._measured(n)
        c = max(1, self.chunk_size // draws)  # transitions a batch; their draws make it chunk_size labels
        starts = range(0, n, c)
        if self.progress and len(starts) > 1:
            starts = tqdm(starts, desc=f"{self.mode} labels ({self.solver})", unit="chunk")
        chunks = [
            self._label_chunk(obs[i : i + c], act[i : i + c], nxt[i : i + c],
                              noise[i * draws : (i + c) * draws], probe[i : i + c], measured[i : i + c])
            for i in starts
        ]
        out = {k: torch.cat([c[k] for c in chunks]) for k in chunks[0]}
        n = out["observation"].shape[0]
        accepted = out["converged"].clone()
        if self.max_distance is not None:
            accepted &= out["distance"] <= self.max_distance
        if self.error_quantile is not None and bool(accepted.any()):
            threshold = torch.quantile(out["label_error"][out["converged"]], self.error_quantile)
            accepted &= out["label_error"] <= threshold
        out["accepted"] = accepted
        out["source_index"] = torch.arange(obs.shape[0]).repeat_interleave(self.num_draws)
        return TensorDict(out, batch_size=[n])


def draws_per_transition(mode: str, num_draws: int) -> int:
    """Labels made per labelled transition: ``num_draws`` disturbed actions for DisturbedAction, one otherwise."""
    return num_draws if mode == "disturbed_action" else 1


def sampled_transitions(n: int, cap: int | None, seed: int) -> torch.Tensor | None:
    """A seeded sample of ``n`` expert rows: None (all of them) without a ``cap`` or with ``n <= cap``, else ``cap``
    rows drawn uniformly without replacement by a generator of ``seed``, in ascending order."""
    if cap is None or n <= cap:
        return None
    return torch.randperm(n, generator=torch.Generator().manual_seed(seed))[:cap].sort().values


def oracle_label_error(
    labels: TensorDictBase, next_state_fn: Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
) -> torch.Tensor:
    """``‖F(s^G, a^G) − target‖``: how far the *true* next state of each label lands from its expert state."""
    with torch.no_grad():
        return (next_state_fn(labels["observation"], labels["action"]) - labels["target_observation"]).norm(dim=-1)
