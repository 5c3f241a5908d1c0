"""Batched root finders for ``s + f(s, a) = target``, one tensor op per iteration for the whole batch."""
from __future__ import annotations

from functools import partial
from typing import Callable

import torch
from torch.func import jvp

ResidualFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


def root_residual(fn: ResidualFn, state: torch.Tensor, action: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    return state + fn(state, action) - target


def state_jacobian(fn: ResidualFn, state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """Per-sample ``∂f/∂s`` as ``[B, d, d]``, one forward-mode product per state dimension.

    Built from JVPs with basis vectors rather than ``vmap(jacrev)`` so it also works for functions with
    data-dependent control flow (e.g. the pendulum's wall).
    """
    d = state.shape[-1]
    columns = []
    for i in range(d):
        basis = torch.zeros_like(state)
        basis[..., i] = 1.0
        _, col = jvp(lambda s: fn(s, action), (state,), (basis,))
        columns.append(col)
    return torch.stack(columns, dim=-1)


def solve_fixed_point(
    fn: ResidualFn,
    init: torch.Tensor,
    action: torch.Tensor,
    target: torch.Tensor,
    *,
    tolerance: float,
    max_iterations: int,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Iterate ``s ← target − f(s, a)``, one model pass per iteration on the unconverged samples only
    (the same pass gives the residual ``s + f(s, a) − target``). Returns (s, converged, ‖residual‖)."""
    state = init.clone()
    residual_norm = torch.full(state.shape[:-1], float("inf"), dtype=state.dtype, device=state.device)
    active = torch.arange(state.shape[0], device=state.device)
    for iteration in range(max_iterations + 1):
        s, a, t = state[active], action[active], target[active]
        fs = fn(s, a)
        res = (s + fs - t).norm(dim=-1)
        residual_norm[active] = res
        unfinished = ~(res <= tolerance)
        if iteration == max_iterations or not bool(unfinished.any()):
            break
        active = active[unfinished]
        state[active] = (t - fs)[unfinished]
    return state, torch.isfinite(residual_norm) & (residual_norm <= tolerance), residual_norm


def solve_newton(
    fn: ResidualFn,
    init: torch.Tensor,
    action: torch.Tensor,
    target: torch.Tensor,
    *,
    tolerance: float,
    max_iterations: int,
    jacobian: ResidualFn | None = None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Newton's method with ``J = I + ∂f/∂s``, batched with a convergence mask: only the samples that
    have not converged are evaluated and updated. ``jacobian(s, a)`` gives ``∂f/∂s`` where ``fn`` has a cheaper
    way than :func:`state_jacobian` (a :class:`~ccil_rl.modules.dynamics.ResidualDynamics`' own linearisation).
    Returns (s, converged, ‖residual‖)."""
    state = init.clone()
    eye = torch.eye(state.shape[-1], dtype=state.dtype, device=state.device)
    active = torch.ones(state.shape[:-1], dtype=torch.bool, device=state.device)
    for _ in range(max_iterations):
        idx = torch.nonzero(active).flatten()
        if len(idx) == 0:
            break
        s, a, t = state[idx], action[idx], target[idx]
        r = root_residual(fn, s, a, t)
        unfinished = r.norm(dim=-1) > tolerance
        active[idx[~unfinished]] = False
        if not bool(unfinished.any()):
            break
        s, a, r = s[unfinished], a[unfinished], r[unfinished]
        jac = eye + (state_jacobian(fn, s, a) if jacobian is None else jacobian(s, a))
        step = torch.linalg.solve(jac, r.unsqueeze(-1)).squeeze(-1)
        state[idx[unfinished]] = s - step
    res = root_residual(fn, state, action, target).norm(dim=-1)
    return state, torch.isfinite(res) & (res <= tolerance), res


def solve_broyden(
    fn: ResidualFn,
    init: torch.Tensor,
    action: torch.Tensor,
    target: torch.Tensor,
    *,
    tolerance: float,
    max_iterations: int,
    jacobian: ResidualFn | None = None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Broyden's ("good") method: ``J = I + ∂f/∂s`` once, at the start, then a rank-one (Sherman–Morrison) update
    of ``J⁻¹`` from each step's change of residual. An iteration costs one pass of ``fn`` where Newton's costs a
    Jacobian (one pass per state dimension). Near the start the root is :func:`solve_newton`'s, within the
    tolerance; where the model has several, far from it, the two can end at different ones. Batched with a
    convergence mask as :func:`solve_newton`; ``jacobian`` as there.
    Returns (s, converged, ‖residual‖)."""
    state = init.clone()
    jacobian = partial(state_jacobian, fn) if jacobian is None else jacobian
    residual = root_residual(fn, state, action, target)
    active = torch.nonzero(~(residual.norm(dim=-1) <= tolerance)).flatten()
    eye = torch.eye(state.shape[-1], dtype=state.dtype, device=state.device)
    inverse, singular = torch.linalg.inv_ex(eye + jacobian(state[active], action[active]))  # rows of ``active``
    inverse[singular != 0] = float("nan")  # no Newton step: the row ends unconverged
    for _ in range(max_iterations):
        if len(active) == 0:
            break
        s, a, t, r = state[active], action[active], target[active], residual[active]
        step = -(inverse @ r.unsqueeze(-1)).squeeze(-1)
        s = s + step
        r_new = root_residual(fn, s, a, t)
        inverse_change = (inverse @ (r_new - r).unsqueeze(-1)).squeeze(-1)
        denominator = (step * inverse_change).sum(-1, keepdim=True)
        update = ((step - inverse_change) / denominator).unsqueeze(-1) * (step.unsqueeze(-2) @ inverse)
        usable = (torch.isfinite(denominator) & (denominator != 0)).unsqueeze(-1)
        inverse = torch.where(usable, inverse + update, inverse)
        state[active], residual[active] = s, r_new
        unfinished = r_new.norm(dim=-1) > tolerance  # a non-finite residual stops too, unconverged
        active, inverse = active[unfinished], inverse[unfinished]
    res = residual.norm(dim=-1)
    return state, torch.isfinite(res) & (res <= tolerance), res
