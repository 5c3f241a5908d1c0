"""TorchRL transforms: ``StateNoise`` (the NoiseBC baseline), ``EvalPerturbation`` (noisy evaluation) and
``StateKick`` (a mid-episode impulse, for robustness sweeps)."""
from __future__ import annotations

from typing import Sequence

import torch
from tensordict import TensorDictBase
from torchrl.envs import Transform

NOISE_MODES = ("gaussian", "uniform_half")


class StateNoise(Transform):
    """Perturb observations and keep their action labels: the NoiseBC baseline (Ke et al. 2021b).

    Meant for the expert replay buffer (``rb.append_transform(StateNoise(...))``), so every sampled batch
    sees fresh noise; it also works on an env's outputs.

    Args:
        sigma: noise size, in units of ``scale`` (the data's per-dimension std makes it "standardised").
        scale: per-dimension scale of the noise (default 1).
        mode: ``gaussian`` adds ``σ·scale·N(0, 1)`` to every row; ``uniform_half`` is the authors'
            release: ``σ·scale·U[0, 1)`` (one-sided) on a random half of the batch.
        seed: seed of the noise generator.
    """

    def __init__(
        self,
        sigma: float,
        *,
        scale: torch.Tensor | float = 1.0,
        mode: str = "gaussian",
        in_keys: Sequence = ("observation",),
        seed: int = 0,
    ) -> None:
        if mode not in NOISE_MODES:
            raise ValueError(f"mode must be one of {NOISE_MODES}, got {mode!r}")
        if sigma < 0:
            raise ValueError(f"sigma must be non-negative, got {sigma}")
        super().__init__(in_keys=list(in_keys), out_keys=list(in_keys))
        self.sigma = float(sigma)
        self.mode = mode
        self.register_buffer("scale", torch.as_tensor(scale, dtype=torch.float32))
        self.generator = torch.Generator().manual_seed(seed)

    def _apply_transform(self, obs: torch.Tensor) -> torch.Tensor:
        if self.mode == "gaussian":
            noise = torch.randn(obs.shape, generator=self.generator, dtype=obs.dtype)
        else:
            noise = torch.rand(obs.shape, generator=self.generator, dtype=obs.dtype)
            rows = torch.rand(obs.shape[:-1], generator=self.generator) < 0.5
            noise = noise * rows.unsqueeze(-1)
        return obs + self.sigma * self.scale.to(obs.dtype) * noise.to(obs.device)

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict_reset)


def perturb_observation(obs: torch.Tensor, sigma: float, generator: torch.Generator) -> torch.Tensor:
    """The release's observation perturbation ``(1 − σ)·obs + σ·u`` with ``u ~ N(0, I)`` drawn from ``generator``."""
    u = torch.randn(obs.shape, generator=generator, dtype=obs.dtype)
    return (1 - sigma) * obs + sigma * u


class EvalPerturbation(Transform):
    """The release's perturbed evaluation: ``obs ← (1−σ_o)·obs + σ_o·u`` and ``a ← (1−σ_a)·a + σ_a·v``.

    ``u`` is drawn from N(0, 1) (observation spaces here are unbounded) and ``v`` uniformly from the
    action box; the env executes the perturbed action while the rollout records the policy's action.
    """

    def __init__(
        self,
        observation_sigma: float = 0.0,
        action_sigma: float = 0.0,
        *,
        action_low: torch.Tensor | float = -1.0,
        action_high: torch.Tensor | float = 1.0,
        seed: int = 0,
    ) -> None:
        if observation_sigma < 0 or action_sigma < 0:
            raise ValueError("perturbation sizes must be non-negative")
        super().__init__(
            in_keys=["observation"], out_keys=["observation"], in_keys_inv=["action"], out_keys_inv=["action"]
        )
        self.observation_sigma = float(observation_sigma)
        self.action_sigma = float(action_sigma)
        self.register_buffer("action_low", torch.as_tensor(action_low, dtype=torch.float32))
        self.register_buffer("action_high", torch.as_tensor(action_high, dtype=torch.float32))
        self.generator = torch.Generator().manual_seed(seed)

    def _apply_transform(self, obs: torch.Tensor) -> torch.Tensor:
        if self.observation_sigma == 0:
            return obs
        return perturb_observation(obs, self.observation_sigma, self.generator)

    def _inv_apply_transform(self, action: torch.Tensor) -> torch.Tensor:
        if self.action_sigma == 0:
            return action
        v = torch.rand(action.shape, generator=self.generator, dtype=action.dtype)
        v = self.action_low + (self.action_high - self.action_low) * v
        return (1 - self.action_sigma) * action + self.action_sigma * v

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict_reset)


class StateKick(Transform):
    """A velocity impulse once per episode: after step ``at_step`` of each row's episode, ``σ·N(0, I)`` is added
    to that row's velocities.

    ``velocity`` names them: indices into the env's ``state`` entry (the project's own simulators, whose state
    travels in the TensorDict), or ``"qvel"`` for gymnasium MuJoCo envs, whose ``data.qvel`` is kicked in the
    sub-envs due. Each row counts its own steps since its last reset, so a row whose episode ends early and
    restarts (a rollout's partial reset) moves no other row's kick. The policy sees the kick in the observation of
    the following step.
    """

    def __init__(self, magnitude: float, at_step: int, velocity: Sequence[int] | str, *, seed: int = 0) -> None:
        if magnitude < 0 or at_step < 1:
            raise ValueError("a kick needs a non-negative magnitude and at_step >= 1")
        super().__init__()
        self.magnitude, self.at_step = float(magnitude), int(at_step)
        self.velocity = velocity if isinstance(velocity, str) else list(velocity)
        self.generator = torch.Generator().manual_seed(seed)
        self.steps = torch.zeros(0, dtype=torch.long)  # per row: steps since its last reset

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        rows = tensordict_reset.batch_size[0]  # a batched env: one row per episode
        if len(self.steps) != rows:
            self.steps = torch.zeros(rows, dtype=torch.long)
        self.steps[reset_rows(tensordict, rows)] = 0
        return tensordict_reset

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        self.steps += 1
        due = torch.nonzero(self.steps == self.at_step).flatten()
        if self.magnitude == 0 or len(due) == 0:
            return next_tensordict
        if self.velocity == "qvel":
            sub_envs = self.parent.base_env._env.envs
            kick_qvel([sub_envs[row] for row in due.tolist()], self.magnitude, self.generator)
            return next_tensordict
        state = next_tensordict.get("state").clone()
        state[due] = kick_state(state[due], self.velocity, self.magnitude, self.generator)
        next_tensordict.set("state", state)
        return next_tensordict


def reset_rows(tensordict: TensorDictBase | None, rows: int) -> torch.Tensor:
    """Which of an env's ``rows`` a reset touches: its ``_reset`` mask, or every row for a reset without one."""
    mask = None if tensordict is None else tensordict.get("_reset", None)
    if mask is None:
        return torch.ones(rows, dtype=torch.bool)
    return mask.reshape(rows, -1).any(-1)


def kick_state(state: torch.Tensor, velocity: Sequence[int], magnitude: float, generator: torch.Generator) -> torch.Tensor:
    """A copy of ``state`` with ``magnitude·N(0, I)`` from ``generator`` added at the ``velocity`` indices."""
    state = state.clone()
    rows = state[..., velocity]
    state[..., velocity] = rows + magnitude * torch.randn(rows.shape, generator=generator, dtype=rows.dtype)
    return state


def kick_qvel(sub_envs: Sequence, magnitude: float, generator: torch.Generator) -> None:
    """Add ``magnitude·N(0, I)`` from ``generator`` to ``data.qvel`` of each gymnasium MuJoCo env in turn."""
    for sub_env in sub_envs:
        qvel = sub_env.unwrapped.data.qvel
        qvel += magnitude * torch.randn(qvel.shape, generator=generator, dtype=torch.float64).numpy()
