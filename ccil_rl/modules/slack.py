"""The state-conditioned slack network of paper Eq. 3 (appendix D.3: a two-layer MLP (64, 32))."""
from __future__ import annotations

import torch
from torch import nn
from torchrl.modules import MLP


class SlackNetwork(nn.Module):
    """Per-sample keep-weights in (0, 1): a weight near 0 lets the dynamics model skip a transition.

    The sigmoid is the relaxation of the L0 count of skipped samples; the loss charges β per skip
    (:class:`~ccil_rl.objectives.dynamics.DynamicsLoss`, paper Eq. 3), so training pushes a sample's weight
    down exactly when its cost ``‖g(x) − t‖² + λ·violation`` exceeds β.
    """

    def __init__(self, obs_dim: int, hidden: tuple[int, ...] = (64, 32), init_bias: float = 3.0) -> None:
        super().__init__()
        self.net = MLP(in_features=obs_dim, out_features=1, num_cells=list(hidden), activation_class=nn.ReLU)
        with torch.no_grad():
            self.net[-1].bias.fill_(init_bias)  # start by keeping every sample

    def forward(self, normalized_observation: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.net(normalized_observation)).squeeze(-1)
