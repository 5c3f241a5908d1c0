"""Would training a seed's three policies as one ensemble pay? Training steps of the release's policy class.

The reference trains three MLP(256, 256) policies one after the other, one Adam step each on its own batch;
``ours`` steps the same three as one batched ensemble (``torch.baddbmm`` layers, one backward pass, one Adam
step), the cheapest form an ensemble takes. Both are timed at the observation/action sizes and batch sizes of
three tasks' policies, on one thread as the pipeline runs them. A ratio near 1 means a step is compute-bound and
an ensemble saves little of it.

``python benchmarks/policy_ensemble.py``
"""
from __future__ import annotations

import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import best_time, case, emit  # noqa: E402

HIDDEN = 256
MEMBERS = 3
STEPS = 100
SHAPES = {"pendulum_cont": (3, 1, 512), "hopper": (11, 3, 256), "metaworld": (39, 4, 256)}  # obs, action, batch


def release_policy(obs_dim: int, action_dim: int) -> torch.nn.Module:
    return torch.nn.Sequential(torch.nn.Linear(obs_dim, HIDDEN), torch.nn.ReLU(), torch.nn.Linear(HIDDEN, HIDDEN),
                               torch.nn.ReLU(), torch.nn.Linear(HIDDEN, action_dim), torch.nn.Tanh())


def one_after_the_other(obs: torch.Tensor, actions: torch.Tensor):
    policies = [release_policy(obs.shape[-1], actions.shape[-1]) for _ in range(MEMBERS)]
    optimizers = [torch.optim.Adam(p.parameters(), lr=1e-3) for p in policies]

    def steps() -> None:
        for _ in range(STEPS):
            for policy, optimizer, x, y in zip(policies, optimizers, obs, actions):
                optimizer.zero_grad()
                ((policy(x) - y) ** 2).mean().backward()
                optimizer.step()
    return steps


def as_one_ensemble(obs: torch.Tensor, actions: torch.Tensor):
    sizes = [obs.shape[-1], HIDDEN, HIDDEN, actions.shape[-1]]
    weights = [torch.nn.Parameter(torch.randn(MEMBERS, i, o) / i ** 0.5) for i, o in zip(sizes, sizes[1:])]
    biases = [torch.nn.Parameter(torch.zeros(MEMBERS, 1, o)) for o in sizes[1:]]
    optimizer = torch.optim.Adam(weights + biases, lr=1e-3)

    def steps() -> None:
        for _ in range(STEPS):
            optimizer.zero_grad()
            hidden = obs
            for layer, (w, b) in enumerate(zip(weights, biases)):
                hidden = torch.baddbmm(b, hidden, w)
                hidden = torch.relu(hidden) if layer < len(weights) - 1 else torch.tanh(hidden)
            ((hidden - actions) ** 2).mean(dim=(1, 2)).sum().backward()
            optimizer.step()
    return steps


def main() -> None:
    torch.set_num_threads(1)
    torch.manual_seed(0)
    cases = []
    for name, (obs_dim, action_dim, batch) in SHAPES.items():
        obs, actions = torch.randn(MEMBERS, batch, obs_dim), torch.randn(MEMBERS, batch, action_dim)
        reference = best_time(one_after_the_other(obs, actions)) / STEPS
        ours = best_time(as_one_ensemble(obs, actions)) / STEPS
        cases.append(case(f"{name}_three_policy_steps", ours * 1e3, reference * 1e3, "ms", higher_is_better=False))
    emit("policy_ensemble", cases, members=MEMBERS, hidden=[HIDDEN, HIDDEN])


if __name__ == "__main__":
    main()
