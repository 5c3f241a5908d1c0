"""The residual dynamics model ``s_{t+1} = s_t + f̂(s_t, a_t)`` as a TensorDictModule."""
from __future__ import annotations

from typing import Sequence

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.modules import MLP

from ccil_rl.modules.lipschitz import (
    JacobianProducts,
    linearize_mlp,
    network_lipschitz_bound,
    power_iteration_norm,
)
from ccil_rl.modules.normalization import Normalizer

PREDICTION_KEY = ("next", "observation_pred")


class ResidualDynamics(nn.Module):
    """MLP on normalised ``(s, a)`` predicting the normalised residual ``s' − s``; raw units in and out.

    Call :meth:`fit_normalization` on the training data before training. ``obs_std_eps`` is added to the state
    input's standard deviations (as the policy's ``obs_std_eps``): in raw units ``∂f̂/∂s`` grows as ``1/σ`` along a
    dimension the data hardly varies, which makes the labels' root problems ill-conditioned there.
    """

    def __init__(
        self,
        obs_dim: int,
        action_dim: int,
        hidden: Sequence[int] = (512, 512),
        activation: str = "relu",
        obs_std_eps: float = 0.0,
    ) -> None:
        super().__init__()
        self.obs_dim, self.action_dim = obs_dim, action_dim
        act = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU}[activation]
        self.net = MLP(
            in_features=obs_dim + action_dim, out_features=obs_dim, num_cells=list(hidden), activation_class=act
        )
        self.obs_norm = Normalizer(obs_dim, std_eps=obs_std_eps)
        self.action_norm = Normalizer(action_dim)
        self.residual_norm = Normalizer(obs_dim)

    @torch.no_grad()
    def fit_normalization(self, data: TensorDictBase) -> "ResidualDynamics":
        obs, nxt = data["observation"], data["next", "observation"]
        self.obs_norm.fit(obs)
        self.action_norm.fit(data["action"])
        self.residual_norm.fit(nxt - obs)
        return self

    def normalized_inputs(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return torch.cat((self.obs_norm(observation), self.action_norm(action)), dim=-1)

    def normalized_residual(self, observation: torch.Tensor, next_observation: torch.Tensor) -> torch.Tensor:
        return self.residual_norm(next_observation - observation)

    def residual(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """``f̂(s, a)`` in raw units."""
        return self.residual_norm.inverse(self.net(self.normalized_inputs(observation, action)))

    def forward(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return observation + self.residual(observation, action)

    def network_lipschitz_bound(self) -> float:
        """Global bound of the network in normalised coordinates (product of layer spectral norms)."""
        return network_lipschitz_bound(self.net)

    def linearize(
        self, observation: torch.Tensor, action: torch.Tensor, wrt: str = "joint"
    ) -> tuple[torch.Tensor, JacobianProducts]:
        """``f̂(s, a)`` in raw units and the products ``v ↦ J v``, ``u ↦ Jᵀ u`` of its Jacobian with respect to
        ``(s, a)`` (``wrt="joint"``) or ``s`` alone (``wrt="state"``), in raw units, at every row."""
        if wrt not in ("joint", "state"):
            raise ValueError(f"wrt must be 'joint' or 'state', got {wrt!r}")
        out, (jvp_net, vjp_net) = linearize_mlp(self.net, self.normalized_inputs(observation, action))
        n_in = self.obs_dim if wrt == "state" else self.obs_dim + self.action_dim
        in_scale = torch.cat((self.obs_norm.scale, self.action_norm.scale)).reciprocal()[:n_in]
        out_scale = self.residual_norm.scale

        def jvp_fn(v: torch.Tensor) -> torch.Tensor:
            v = v * in_scale
            if wrt == "state":
                v = torch.cat((v, v.new_zeros(*v.shape[:-1], self.action_dim)), -1)
            return jvp_net(v) * out_scale

        def vjp_fn(u: torch.Tensor) -> torch.Tensor:
            return vjp_net(u * out_scale)[..., :n_in] * in_scale

        return self.residual_norm.inverse(out), (jvp_fn, vjp_fn)

    @torch.no_grad()
    def state_jacobian(self, observation: torch.Tensor, action: torch.Tensor, chunk: int = 2048) -> torch.Tensor:
        """Per-row ``∂f̂/∂s`` ``[B, d, d]`` in raw units, from one forward pass per ``chunk`` rows: every basis vector
        pushed through the network's own linearisation at once, instead of a ``torch.func`` pass per state dimension."""
        d = self.obs_dim
        basis = torch.eye(d, dtype=observation.dtype, device=observation.device).unsqueeze(1)
        blocks = []
        for i in range(0, observation.shape[0], chunk):
            _, (jvp_fn, _) = self.linearize(observation[i:i + chunk], action[i:i + chunk], wrt="state")
            rows = min(chunk, observation.shape[0] - i)
            blocks.append(jvp_fn(basis.expand(d, rows, d)).permute(1, 2, 0))  # [rows, out, in]
        return torch.cat(blocks) if blocks else observation.new_empty(0, d, d)

    @torch.no_grad()
    def state_jacobian_norm(
        self, observation: torch.Tensor, action: torch.Tensor, iterations: int = 20
    ) -> torch.Tensor:
        """Per-sample local Lipschitz figure ``‖∂f̂/∂s‖₂`` in raw units (what the label solvers see)."""
        _, products = self.linearize(observation, action, wrt="state")
        return power_iteration_norm(products, torch.randn(observation.shape), iterations=iterations)


def make_dynamics_module(model: ResidualDynamics) -> TensorDictModule:
    """Wrap a :class:`ResidualDynamics`: reads ``observation``, ``action``; writes ``("next", "observation_pred")``."""
    return TensorDictModule(model, in_keys=["observation", "action"], out_keys=[PREDICTION_KEY])
