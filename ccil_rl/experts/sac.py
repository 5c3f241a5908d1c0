"""Soft actor-critic networks for the MuJoCo experts, and the deterministic expert built from a trained actor.

The actor is TorchRL's standard ``ProbabilisticActor`` with a ``TanhNormal`` head; the expert that records
demonstrations acts with ``tanh(loc)`` (the distribution's mode before squashing), a plain deterministic
``TensorDictModule`` whose weights are a small committed file (zero-padded where the weights take more
observation values than the env gives: Ant's contact forces).
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Sequence

import torch
from tensordict.nn import NormalParamExtractor, TensorDictModule
from torch import nn
from torchrl.modules import MLP, ProbabilisticActor, TanhNormal, ValueOperator
from torchrl.envs.utils import ExplorationType

from ccil_rl.envs.mujoco import DIMS
from ccil_rl.errors import DataError

WEIGHTS_DIR = Path(__file__).parent / "weights"


def make_actor_net(obs_dim: int, action_dim: int, hidden: Sequence[int] = (256, 256)) -> nn.Module:
    """``observation -> (loc, scale)`` of the squashed Gaussian policy."""
    return nn.Sequential(
        MLP(in_features=obs_dim, out_features=2 * action_dim, num_cells=list(hidden), activation_class=nn.ReLU),
        NormalParamExtractor(scale_mapping="biased_softplus_1.0", scale_lb=1e-4),
    )


def make_sac_actor(obs_dim: int, action_dim: int, hidden: Sequence[int] = (256, 256)) -> ProbabilisticActor:
    """The exploring SAC actor over actions in [-1, 1]."""
    module = TensorDictModule(make_actor_net(obs_dim, action_dim, hidden), ["observation"], ["loc", "scale"])
    return ProbabilisticActor(
        module,
        in_keys=["loc", "scale"],
        distribution_class=TanhNormal,
        distribution_kwargs={"low": -torch.ones(action_dim), "high": torch.ones(action_dim)},
        default_interaction_type=ExplorationType.RANDOM,
        return_log_prob=False,
    )


def make_qvalue(obs_dim: int, action_dim: int, hidden: Sequence[int] = (256, 256)) -> ValueOperator:
    """``(observation, action) -> state_action_value``."""
    net = MLP(in_features=obs_dim + action_dim, out_features=1, num_cells=list(hidden), activation_class=nn.ReLU)
    return ValueOperator(net, in_keys=["observation", "action"])


class SquashedMean(nn.Module):
    """``tanh(loc)`` of an actor net: the deterministic action of a trained SAC policy."""

    def __init__(self, actor_net: nn.Module):
        super().__init__()
        self.actor_net = actor_net

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        loc, _ = self.actor_net(observation)
        return torch.tanh(loc)


class TrailingZeros(nn.Module):
    """The observation with ``count`` zeros appended: the input of a net trained on an observation that held
    values the env now leaves out at its end (Ant's contact forces)."""

    def __init__(self, count: int):
        super().__init__()
        self.count = count

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return torch.cat((observation, observation.new_zeros(*observation.shape[:-1], self.count)), -1)


def deterministic_expert(actor_net: nn.Module) -> TensorDictModule:
    """The expert module (``observation -> action``) of an actor net."""
    return TensorDictModule(SquashedMean(actor_net), ["observation"], ["action"])


def expert_weights_path(task: str) -> Path:
    return WEIGHTS_DIR / f"{task}_sac.pt"


def load_sac_expert(task: str, obs_dim: int | None = None) -> TensorDictModule:
    """The committed SAC expert of ``task``, acting on ``obs_dim`` observation values (default: the task's in
    ``DIMS``); a :class:`DataError` saying how to train one if it is missing.

    Weights trained on a wider observation get zeros for the values left out: the committed Ant expert was
    trained with Ant-v5's 78 contact forces, which the env now leaves out; fed zeros in their place, as in the
    paper's D4RL data, it still walks (about 3770 instead of 4000).
    """
    path = expert_weights_path(task)
    info_path = path.with_suffix(".json")
    if not path.exists() or not info_path.exists():
        raise DataError(
            f"expert: no trained weights for '{task}' at {path}; train them with "
            f"`python scripts/train_mujoco_expert.py --task {task}` or use data=d4rl_paper where available"
        )
    info = json.loads(info_path.read_text())
    net = make_actor_net(info["obs_dim"], info["action_dim"], info["hidden"])
    net.load_state_dict(torch.load(path, map_location="cpu", weights_only=True))
    width = info["obs_dim"]  # the observation width the weights take (load_state_dict checked the shapes)
    if obs_dim is None:
        obs_dim = DIMS[task][0] if task in DIMS else width
    if obs_dim > width:
        raise DataError(f"expert: the weights of '{task}' at {path} take {width} observation values, "
                        f"the env gives {obs_dim}; retrain them")
    net = net.eval()
    return deterministic_expert(net if obs_dim == width else nn.Sequential(TrailingZeros(width - obs_dim), net))
