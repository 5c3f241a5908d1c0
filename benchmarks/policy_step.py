"""Where a policy training step goes: the pipeline's Trainer against a bare loop of the same network and Adam.

``ours`` is one optimiser step of :func:`ccil_rl.training.make_offline_trainer` on the release's policy class
(MLP(256, 256), tanh output) at pendulum_cont's sizes (3 inputs, 1 action, batch 512, 525,000 rows: CCIL's
training set), sampling from the pipeline's replay buffer. The references are a bare loop (random rows indexed
from tensors, MSE, backward, Adam) and the network's forward and backward pass alone on a fixed batch. Trainer ÷
bare loop is what the TorchRL machinery (hooks, replay buffer, loss module, finite-loss guard, gradient norm)
costs; forward+backward ÷ bare loop is the share no change around the network can remove.

``python benchmarks/policy_step.py``
"""
from __future__ import annotations

import sys
import warnings
from pathlib import Path

import torch
from tensordict import TensorDict
from torchrl.objectives import BCLoss

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import best_time, case, emit  # noqa: E402

from ccil_rl.data.buffers import make_buffer  # noqa: E402
from ccil_rl.modules.policy import make_bc_policy  # noqa: E402
from ccil_rl.training import make_offline_trainer  # noqa: E402

ROWS, OBS, ACT, BATCH, STEPS = 525_000, 3, 1, 512, 500


def main() -> None:
    torch.set_num_threads(1)
    warnings.filterwarnings("ignore")
    gen = torch.Generator().manual_seed(0)
    obs, act = torch.randn(ROWS, OBS, generator=gen), torch.rand(ROWS, ACT, generator=gen) * 2 - 1
    policy = make_bc_policy(OBS, ACT, -torch.ones(ACT), torch.ones(ACT), hidden=(256, 256), tanh_output=True,
                            observations=obs, actions=act)
    buffer = make_buffer(TensorDict({"observation": obs, "action": act}, batch_size=[ROWS]))

    def trainer_steps() -> None:
        make_offline_trainer(BCLoss(policy, loss_function="mse"), buffer, optim_steps=STEPS, batch_size=BATCH,
                             lr=1e-3, logger=None, progress_bar=False, stage="benchmark").train()

    optimizer = torch.optim.Adam(policy.parameters(), lr=1e-3)

    def bare_steps() -> None:
        for _ in range(STEPS):
            rows = torch.randint(ROWS, (BATCH,))
            loss = torch.nn.functional.mse_loss(policy.module(obs[rows]), act[rows])
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()

    x, y = obs[:BATCH], act[:BATCH]

    def forward_backward() -> None:
        for _ in range(STEPS):
            policy.zero_grad()
            torch.nn.functional.mse_loss(policy.module(x), y).backward()

    ms = {name: 1e3 * best_time(fn) / STEPS for name, fn in
          (("trainer", trainer_steps), ("bare", bare_steps), ("forward_backward", forward_backward))}
    emit("policy_step", [
        case("trainer_vs_bare_loop", ms["trainer"], ms["bare"], "ms/step", higher_is_better=False),
        case("forward_backward_vs_bare_loop", ms["forward_backward"], ms["bare"], "ms/step", higher_is_better=False),
    ], sizes={"rows": ROWS, "observation": OBS, "action": ACT, "batch": BATCH, "hidden": [256, 256]}, steps=STEPS)


if __name__ == "__main__":
    main()
