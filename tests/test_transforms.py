"""StateNoise (NoiseBC) on replay buffers and EvalPerturbation (noisy evaluation) on the pendulum env."""
from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, ReplayBuffer
from torchrl.envs import TransformedEnv

from ccil_rl.data.buffers import make_buffer
from ccil_rl.envs.pendulum import MAX_TORQUE, make_pendulum_env, pendulum_step
from ccil_rl.experts.pendulum import make_pendulum_expert
from ccil_rl.transforms import EvalPerturbation, StateNoise

pytestmark = pytest.mark.filterwarnings("ignore:Nested TransformedEnvs:UserWarning")

CONST = torch.tensor([1.0, -2.0, 3.0])
SCALE = torch.tensor([1.0, 2.0, 0.5])
N = 4096


def _constant_data(n=N):
    return TensorDict(
        {"observation": CONST.expand(n, 3).clone(), "action": torch.arange(n, dtype=torch.float32).unsqueeze(-1)},
        batch_size=[n],
    )


def _check_actions_untouched(batch, n=N):
    a = batch["action"].squeeze(-1)
    assert torch.equal(a, a.round()) and (a >= 0).all() and (a < n).all()


# ---------------------------------------------------------------------------------------- StateNoise
def test_state_noise_gaussian_statistics():
    sigma = 0.1
    buffer = make_buffer(_constant_data(), transform=StateNoise(sigma, scale=SCALE, seed=0))
    batch = buffer.sample(N)
    noise = batch["observation"] - CONST
    expected_std = sigma * SCALE
    assert (noise.mean(0).abs() < 4 * expected_std / N**0.5).all()
    torch.testing.assert_close(noise.std(0), expected_std, rtol=0.05, atol=0)
    assert (noise != 0).all()  # every row is perturbed
    _check_actions_untouched(batch)
    assert set(batch.keys()) == {"observation", "action"}


def test_state_noise_fresh_per_sample_and_storage_untouched():
    buffer = make_buffer(_constant_data(64), transform=StateNoise(0.5, seed=0))
    first, second = buffer.sample(64), buffer.sample(64)
    assert not torch.allclose(first["observation"], second["observation"])
    stored = buffer.storage.get(torch.arange(64))
    assert torch.equal(stored["observation"], CONST.expand(64, 3))


def test_state_noise_seeded():
    make = lambda seed: StateNoise(0.1, seed=seed)(_constant_data(16))["observation"]
    assert torch.equal(make(3), make(3)) and not torch.equal(make(3), make(4))


def test_state_noise_uniform_half():
    sigma = 0.2
    buffer = make_buffer(_constant_data(), transform=StateNoise(sigma, scale=SCALE, mode="uniform_half", seed=0))
    batch = buffer.sample(N)
    shift = batch["observation"] - CONST
    unchanged = (shift == 0).all(-1)
    assert abs(float(unchanged.float().mean()) - 0.5) < 0.04
    moved = shift[~unchanged]
    bound = sigma * SCALE
    # a one-sided shift in [0, σ·scale) on every dimension of a perturbed row (up to float rounding of CONST + shift)
    assert (moved >= 0).all() and (moved > 0).all(-1).all()
    assert (moved <= bound * (1 + 1e-5) + 1e-6).all()
    torch.testing.assert_close(moved.mean(0), bound / 2, rtol=0.06, atol=0)
    _check_actions_untouched(batch)


def test_state_noise_zero_sigma_is_identity_and_bad_arguments():
    data = _constant_data(32)
    out = StateNoise(0.0)(data.clone())
    assert torch.equal(out["observation"], data["observation"])
    with pytest.raises(ValueError, match="mode"):
        StateNoise(0.1, mode="laplace")
    with pytest.raises(ValueError, match="sigma"):
        StateNoise(-0.1)


def test_state_noise_on_a_plain_torchrl_replay_buffer():
    rb = ReplayBuffer(storage=LazyTensorStorage(N))
    rb.extend(_constant_data())
    rb.append_transform(StateNoise(0.1, scale=SCALE, seed=0))
    batch = rb.sample(2048)
    torch.testing.assert_close((batch["observation"] - CONST).std(0), 0.1 * SCALE, rtol=0.08, atol=0)
    _check_actions_untouched(batch)


# ---------------------------------------------------------------------------------- EvalPerturbation
def _perturbed_env(n, seed, obs_sigma, act_sigma, transform_seed):
    return TransformedEnv(
        make_pendulum_env(n, seed),
        EvalPerturbation(obs_sigma, act_sigma, action_low=-MAX_TORQUE, action_high=MAX_TORQUE, seed=transform_seed),
    )


def test_eval_perturbation_zero_is_the_identity():
    expert = make_pendulum_expert()
    base = make_pendulum_env(6, 3).rollout(50, expert, break_when_any_done=False)
    wrapped = _perturbed_env(6, 3, 0.0, 0.0, 0).rollout(50, expert, break_when_any_done=False)
    for key in base.keys(True, True):
        assert torch.equal(wrapped[key], base[key]), key


def test_eval_perturbation_mixes_the_first_observation():
    sigma, n = 0.2, 2000
    true0 = make_pendulum_env(n, 3).reset()["observation"]
    env = _perturbed_env(n, 3, sigma, 0.0, 5)
    seen = env.reset()["observation"]
    u = torch.randn(true0.shape, generator=torch.Generator().manual_seed(5))
    torch.testing.assert_close(seen, (1 - sigma) * true0 + sigma * u)
    # u is standard normal
    u_hat = (seen - (1 - sigma) * true0) / sigma
    assert (u_hat.mean(0).abs() < 0.1).all() and ((u_hat.std(0) - 1).abs() < 0.1).all()


def test_eval_perturbation_records_the_policy_action_and_executes_the_mixed_one():
    sigma, n, steps = 0.3, 6, 20
    expert = make_pendulum_expert()
    rollout = _perturbed_env(n, 3, 0.0, sigma, 7).rollout(steps, expert, break_when_any_done=False)
    # the recorded action is the policy's action on the observation it saw
    torch.testing.assert_close(rollout["action"], expert.module(rollout["observation"]), rtol=0, atol=0)
    # the env executed (1 − σ)·a + σ·v with v uniform on the action box
    g = torch.Generator().manual_seed(7)
    for t in range(steps):
        v = -MAX_TORQUE + 2 * MAX_TORQUE * torch.rand((n, 1), generator=g)
        executed = (1 - sigma) * rollout["action"][:, t] + sigma * v
        torch.testing.assert_close(rollout["next", "observation"][:, t], pendulum_step(rollout["observation"][:, t], executed))
    assert not torch.allclose(rollout["next", "observation"], pendulum_step(rollout["observation"], rollout["action"]))


def test_eval_perturbation_rejects_negative_sizes():
    with pytest.raises(ValueError):
        EvalPerturbation(-0.1)
    with pytest.raises(ValueError):
        EvalPerturbation(0.0, -0.1)


def test_eval_perturbation_does_not_change_the_physics():
    sigma, n, steps = 0.2, 6, 20
    expert = make_pendulum_expert()
    rollout = _perturbed_env(n, 3, sigma, 0.0, 5).rollout(steps, expert, break_when_any_done=False)
    g = torch.Generator().manual_seed(5)
    true = make_pendulum_env(n, 3).reset()["observation"]
    for t in range(steps):
        u = torch.randn(true.shape, generator=g)
        torch.testing.assert_close(rollout["observation"][:, t], (1 - sigma) * true + sigma * u)
        true = pendulum_step(true, rollout["action"][:, t])


def test_perturbed_env_leaves_the_env_it_wraps_as_it_was():
    from ccil_rl.evaluation import perturbed_env

    env = make_pendulum_env(num_envs=2, seed=0)  # an env a factory might hand out twice
    before = repr(env.transform)
    first = perturbed_env(lambda n, s: env, 2, 0, observation_noise=0.1, action_noise=0.1)
    second = perturbed_env(lambda n, s: env, 2, 0, observation_noise=0.1, action_noise=0.1)
    assert repr(env.transform) == before
    assert sum(isinstance(t, EvalPerturbation) for t in second.transform) == 1  # not stacked on the first's
    assert first.base_env is env.base_env
