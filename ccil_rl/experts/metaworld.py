"""MetaWorld's scripted policies (``metaworld.policies``) as batched TensorDictModules."""
from __future__ import annotations

import warnings

import numpy as np
import torch
from tensordict.nn import TensorDictModule
from torch import nn

from ccil_rl.envs.metaworld import ACTION_DIM, OBS_DIM


class MetaWorldExpertNet(nn.Module):
    """``observation [..., 39] -> action [..., 4]``: the task's scripted policy applied row by row.

    The scripted policies are stateless functions of one observation. Their actions are clipped to the
    action box [−1, 1], which is what the env applies anyway, so the recorded action is the executed one.
    """

    def __init__(self, task: str) -> None:
        super().__init__()
        from metaworld.policies import ENV_POLICY_MAP

        if task not in ENV_POLICY_MAP:
            raise ValueError(f"no MetaWorld scripted policy for task '{task}'")
        self.task = task
        self.policy = ENV_POLICY_MAP[task]()

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        if observation.shape[-1] != OBS_DIM:
            raise ValueError(f"expected observations of size {OBS_DIM}, got shape {tuple(observation.shape)}")
        rows = observation.detach().reshape(-1, OBS_DIM).cpu().double().numpy()
        with warnings.catch_warnings():
            # the policies warn whenever their proportional gains exceed the action box the env clips to
            warnings.filterwarnings("ignore", message="Constant\\(s\\) may be too high")
            actions = np.stack([self.policy.get_action(row) for row in rows]) if len(rows) else np.zeros((0, ACTION_DIM))
        action = torch.as_tensor(actions, dtype=torch.float32).clamp(-1.0, 1.0)
        return action.reshape(*observation.shape[:-1], ACTION_DIM).to(observation.device)


def make_metaworld_expert(task: str) -> TensorDictModule:
    """The scripted expert of ``task`` (e.g. ``"push-v3"``) reading ``observation`` and writing ``action``."""
    return TensorDictModule(MetaWorldExpertNet(task), in_keys=["observation"], out_keys=["action"])
