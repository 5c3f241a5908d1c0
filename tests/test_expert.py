"""The appendix's pendulum expert: LQR near the top, energy shaping elsewhere."""
from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule

from ccil_rl.envs.pendulum import EPISODE_STEPS, MAX_TORQUE, is_upright
from ccil_rl.experts.pendulum import LQR_GAINS, LQR_REGION, make_pendulum_expert
from ccil_rl.tasks import get_task


def _state(theta, omega):
    theta, omega = torch.as_tensor(theta, dtype=torch.float32), torch.as_tensor(omega, dtype=torch.float32)
    return torch.stack((theta.sin(), theta.cos(), omega), -1)


@pytest.mark.parametrize("task_name", ["pendulum_cont", "pendulum_disc"])
def test_expert_swings_up_from_the_reset_distribution(task_name):
    task = get_task(task_name)
    env = task.make_env(100, seed=123)
    rollout = env.rollout(EPISODE_STEPS, task.make_expert(), break_when_any_done=False)
    upright = is_upright(rollout["next", "observation"][:, -1])
    assert upright.float().mean() >= 0.95
    torch.testing.assert_close(task.success_fn(rollout), upright)
    # it also stays up: the last 50 states are all upright for the successful episodes
    late = is_upright(rollout["next", "observation"][:, -50:]).all(-1)
    assert late[upright].float().mean() >= 0.95


def test_expert_is_a_tensordict_module_within_bounds():
    expert = make_pendulum_expert()
    assert isinstance(expert, TensorDictModule)
    assert list(expert.in_keys) == ["observation"] and list(expert.out_keys) == ["action"]
    g = torch.Generator().manual_seed(0)
    obs = _state(torch.rand(1000, generator=g) * 2 * math.pi, torch.randn(1000, generator=g) * 10)
    td = expert(TensorDict({"observation": obs}, batch_size=[1000]))
    action = td["action"]
    assert action.shape == (1000, 1) and action.dtype == torch.float32
    assert (action.abs() <= MAX_TORQUE).all()
    assert (action.abs() == MAX_TORQUE).any()  # large velocities saturate
    # batch shapes pass through
    assert expert(TensorDict({"observation": obs.reshape(10, 100, 3)}, batch_size=[10, 100]))["action"].shape == (10, 100, 1)


@pytest.mark.parametrize(
    "dtheta,omega",
    [(0.05, 0.1), (-0.02, -0.1), (0.09, -0.3), (-0.099, 0.2), (0.0, 0.0), (0.03, 0.0)],
)
def test_lqr_branch_near_the_top(dtheta, omega):
    net = make_pendulum_expert().module
    torque = float(net(_state([math.pi + dtheta], [omega])))
    expected = -LQR_GAINS[0] * dtheta - LQR_GAINS[1] * omega
    expected = max(-MAX_TORQUE, min(MAX_TORQUE, expected))
    assert torque == pytest.approx(expected, abs=1e-4)
    assert LQR_GAINS == (20.11, 7.08) and LQR_REGION == 0.1


def test_lqr_branch_hand_values():
    net = make_pendulum_expert().module
    assert float(net(_state([math.pi + 0.05], [0.1]))) == pytest.approx(-20.11 * 0.05 - 7.08 * 0.1, abs=1e-4)  # −1.7135
    assert float(net(_state([math.pi - 0.08], [0.5]))) == pytest.approx(20.11 * 0.08 - 7.08 * 0.5, abs=1e-4)  # −1.9312
    assert float(net(_state([math.pi + 0.09], [0.5]))) == pytest.approx(-MAX_TORQUE)  # clamped


@pytest.mark.parametrize("theta,omega", [(0.0, 0.1), (1.0, -0.5), (2.5, 0.7), (math.pi + 0.2, 0.3), (5.0, -1.0)])
def test_energy_shaping_branch(theta, omega):
    net = make_pendulum_expert().module
    torque = float(net(_state([theta], [omega])))
    expected = -omega * (0.5 * omega**2 - 9.81 * math.cos(theta) - 9.81)
    assert torque == pytest.approx(max(-MAX_TORQUE, min(MAX_TORQUE, expected)), abs=1e-4)


def test_expert_holds_the_pendulum_upright():
    task = get_task("pendulum_cont")
    env = task.make_env(4, seed=0)
    td = env.reset()
    td["observation"] = _state(torch.tensor([math.pi - 0.05, math.pi + 0.05, math.pi, math.pi]), torch.tensor([0.1, -0.1, 0.3, -0.3]))
    td["state"] = td["observation"].clone()
    rollout = env.rollout(200, task.make_expert(), tensordict=td, auto_reset=False, break_when_any_done=False)
    assert is_upright(rollout["next", "observation"], tolerance=0.1).all()
