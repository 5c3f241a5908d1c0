"""The batched pendulum (appendix D.1) and its wall: specs, integrator, reward, resets, truncation, wall."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.integrate import solve_ivp
from torchrl.envs.utils import check_env_specs

from ccil_rl.envs import pendulum as P
from ccil_rl.envs.pendulum import _offset_from_wall
from ccil_rl.experts.pendulum import make_pendulum_expert
from ccil_rl.tasks import get_task

WALL = P.DEFAULT_WALL_ANGLE


def _state(theta, omega, dtype=torch.float32):
    theta = torch.as_tensor(theta, dtype=dtype)
    omega = torch.as_tensor(omega, dtype=dtype)
    return torch.stack((theta.sin(), theta.cos(), omega), dim=-1)


def _reference_step(theta: float, omega: float, torque: float, dt: float = P.DT) -> np.ndarray:
    """The 2-d angle ODE θ̈ = −(g/l) sin θ + a, integrated by scipy to 1e-10 relative accuracy."""
    sol = solve_ivp(
        lambda t, y: [y[1], -(P.GRAVITY / P.LENGTH) * np.sin(y[0]) + torque],
        (0.0, dt), [theta, omega], rtol=1e-10, atol=1e-12,
    )
    th, om = sol.y[:, -1]
    return np.array([np.sin(th), np.cos(th), om])


def _crossed_wall(prev: torch.Tensor, nxt: torch.Tensor) -> torch.Tensor:
    """A sign change of the offset from the wall that is not the wrap at ±π."""
    o1, o2 = _offset_from_wall(prev, WALL), _offset_from_wall(nxt, WALL)
    return (torch.sign(o1) * torch.sign(o2) < 0) & ((o1 - o2).abs() < math.pi)


@pytest.mark.parametrize("discontinuous", [False, True])
def test_check_env_specs(discontinuous):
    env = P.make_pendulum_env(4, seed=0, discontinuous=discontinuous)
    check_env_specs(env)
    assert tuple(env.batch_size) == (4,)
    assert env.action_spec.shape[-1] == 1
    assert float(env.action_spec.space.low.min()) == -P.MAX_TORQUE
    assert float(env.action_spec.space.high.max()) == P.MAX_TORQUE


@pytest.mark.parametrize("dtype,tol", [(torch.float32, 1e-4), (torch.float64, 1e-5)])
def test_rk4_step_matches_solve_ivp(dtype, tol):
    g = torch.Generator().manual_seed(0)
    n = 40
    theta = torch.rand(n, generator=g, dtype=torch.float64) * 2 * math.pi
    omega = (torch.rand(n, generator=g, dtype=torch.float64) * 2 - 1) * 8
    torque = (torch.rand(n, generator=g, dtype=torch.float64) * 2 - 1) * P.MAX_TORQUE
    out = P.pendulum_step(_state(theta, omega, dtype), torque.to(dtype).unsqueeze(-1))
    assert out.dtype == dtype and out.shape == (n, 3)
    ref = np.stack([_reference_step(float(t), float(o), float(a)) for t, o, a in zip(theta, omega, torque)])
    np.testing.assert_allclose(out.double().numpy(), ref, atol=tol, rtol=0)


def test_torque_is_clamped():
    g = torch.Generator().manual_seed(1)
    s = _state(torch.rand(16, generator=g) * 6, torch.randn(16, generator=g))
    big = torch.full((16, 1), 50.0)
    torch.testing.assert_close(P.pendulum_step(s, big), P.pendulum_step(s, torch.full((16, 1), 3.0)))
    torch.testing.assert_close(P.pendulum_step(s, -big), P.pendulum_step(s, torch.full((16, 1), -3.0)))
    # the clamped torque is what the reference integrates too
    ref = _reference_step(1.0, 0.5, 3.0)
    np.testing.assert_allclose(P.pendulum_step(_state([1.0], [0.5]), torch.tensor([[9.0]]))[0].numpy(), ref, atol=1e-4)
    # and the env's step applies the same clamp
    env = P.make_pendulum_env(16, seed=0)
    td = env.reset()
    td["observation"] = s
    td["state"] = s.clone()
    td["action"] = big
    out = env.step(td)
    torch.testing.assert_close(out["next", "observation"], P.pendulum_step(s, torch.full((16, 1), 3.0)))
    torch.testing.assert_close(out["next", "reward"], P.pendulum_reward(s, torch.full((16, 1), 3.0)))


@pytest.mark.parametrize(
    "theta,omega,torque,expected",
    [
        (0.0, 0.0, 0.0, -0.5 * math.pi**2),  # hanging down, at rest
        (math.pi, 0.0, 0.0, 0.0),  # upright, at rest: the best reward
        (math.pi, 2.0, 1.0, -0.5 * 4.0 - 0.5 * 1.0),
        (-0.5, 0.0, 0.0, -0.5 * (2 * math.pi - 0.5 - math.pi) ** 2),  # θ normalised into [0, 2π)
        (0.5, -1.0, -2.0, -0.5 * ((0.5 - math.pi) ** 2 + 1.0) - 0.5 * 4.0),
        (math.pi, 0.0, 5.0, -0.5 * 9.0),  # the torque is clamped to 3 before it is charged
    ],
)
def test_reward_formula(theta, omega, torque, expected):
    s = _state([theta], [omega], torch.float64)
    r = P.pendulum_reward(s, torch.tensor([[torque]], dtype=torch.float64))
    assert r.shape == (1, 1)
    assert float(r) == pytest.approx(expected, abs=1e-6)


def test_env_reward_is_of_the_pre_step_state():
    env = P.make_pendulum_env(3, seed=0)
    td = env.reset()
    s = _state([0.0, math.pi, 2.0], [0.0, 1.0, -2.0])
    a = torch.tensor([[0.0], [1.0], [-3.0]])
    td["observation"], td["state"], td["action"] = s, s.clone(), a
    out = env.step(td)
    torch.testing.assert_close(out["next", "reward"], P.pendulum_reward(s, a))
    assert float(out["next", "reward"][0]) == pytest.approx(-0.5 * math.pi**2, abs=1e-5)


def test_seeded_resets_are_reproducible_and_differ_across_seeds():
    a = P.make_pendulum_env(8, seed=3).reset()["observation"]
    b = P.make_pendulum_env(8, seed=3).reset()["observation"]
    c = P.make_pendulum_env(8, seed=4).reset()["observation"]
    assert torch.equal(a, b)
    assert not torch.allclose(a, c)
    env = P.make_pendulum_env(8, seed=3)
    first, second = env.reset()["observation"], env.reset()["observation"]
    assert torch.equal(first, a)
    assert not torch.allclose(first, second)  # the reset stream moves on
    # the continuous and the discontinuous task share the reset distribution
    assert torch.equal(P.make_pendulum_env(8, seed=3, discontinuous=True).reset()["observation"], a)


def test_reset_distribution():
    obs = P.make_pendulum_env(4000, seed=0).reset()["observation"]
    assert obs.shape == (4000, 3) and obs.dtype == torch.float32
    torch.testing.assert_close(obs[:, 0] ** 2 + obs[:, 1] ** 2, torch.ones(4000))
    theta = torch.atan2(obs[:, 0], obs[:, 1])
    omega = obs[:, 2]
    assert (theta.abs() < 1).all() and (omega.abs() < 0.5).all()
    # spread over the whole range, not a point
    assert theta.min() < -0.95 and theta.max() > 0.95
    assert omega.min() < -0.45 and omega.max() > 0.45
    assert abs(float(theta.mean())) < 0.05 and abs(float(omega.mean())) < 0.03


@pytest.mark.parametrize("discontinuous", [False, True])
def test_500_step_truncation(discontinuous):
    env = P.make_pendulum_env(2, seed=0, discontinuous=discontinuous)
    r = env.rollout(P.EPISODE_STEPS, make_pendulum_expert(), break_when_any_done=False)
    assert r.shape == (2, P.EPISODE_STEPS)
    truncated = r["next", "truncated"].squeeze(-1)
    assert truncated[:, -1].all()
    assert not truncated[:, :-1].any()
    assert not r["next", "terminated"].any()
    assert torch.equal(r["next", "done"].squeeze(-1), truncated)
    assert (r["next", "step_count"][:, -1] == P.EPISODE_STEPS).all()


def test_custom_max_steps():
    env = P.make_pendulum_env(2, seed=0, max_steps=7)
    r = env.rollout(7, break_when_any_done=False)
    assert r["next", "truncated"][:, -1].all() and not r["next", "truncated"][:, :-1].any()


def _rollout_states(step_fn, s0: torch.Tensor, steps: int, actions) -> torch.Tensor:
    states = [s0]
    s = s0
    for t in range(steps):
        s = step_fn(s, actions(s, t))
        states.append(s)
    return torch.stack(states, 1)


def test_wall_is_never_crossed_in_env_rollouts():
    """Expert and random rollouts of the discontinuous env from its reset distribution (which straddles the wall)."""
    env = P.make_pendulum_env(64, seed=0, discontinuous=True)
    for policy in (make_pendulum_expert(), None):
        r = env.rollout(P.EPISODE_STEPS, policy, break_when_any_done=False)
        assert not _crossed_wall(r["observation"], r["next", "observation"]).any()
        # consecutive transitions chain
        torch.testing.assert_close(r["next", "observation"][:, :-1], r["observation"][:, 1:])
    # the reset distribution has pendulums on both sides of the wall
    offsets = _offset_from_wall(env.reset()["observation"], WALL)
    assert (offsets > 0).any() and (offsets < 0).any()


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_wall_is_never_crossed_from_adversarial_states(dtype):
    """Start right next to the wall, flying at it, under random and expert torques."""
    g = torch.Generator().manual_seed(0)
    n = 3000
    side = torch.where(torch.rand(n, generator=g) < 0.5, 1.0, -1.0).to(dtype)
    gap = torch.cat((torch.rand(n // 2, generator=g) * 1e-2, torch.rand(n - n // 2, generator=g) * 1e-5)).to(dtype)
    speed = (torch.rand(n, generator=g) * 25).to(dtype)
    s0 = _state(WALL + side * gap, -side * speed, dtype)
    step = lambda s, a: P.pendulum_step(s, a, WALL)
    rand = lambda s, t: ((torch.rand(n, 1, generator=g) * 2 - 1) * 4).to(dtype)
    expert = make_pendulum_expert().module
    for actions in (rand, lambda s, t: expert(s.float()).to(dtype)):
        states = _rollout_states(step, s0, 150, actions)
        assert not _crossed_wall(states[:, :-1], states[:, 1:]).any()
        assert torch.isfinite(states).all()
        # without the wall a good share of them would have gone through it in the first step
        free = P.pendulum_step(s0, actions(s0, 0))
        assert _crossed_wall(s0, free).float().mean() > 0.5


def test_wall_is_never_crossed_by_a_pendulum_resting_on_it():
    """A slow pendulum pushed into the wall by gravity and torque stays on its side."""
    n = 200
    side = torch.where(torch.arange(n) % 2 == 0, 1.0, -1.0)
    s0 = _state(WALL + side * 1e-4, -side * torch.linspace(0.0, 0.3, n))
    push = lambda s, t: (-side * 3.0).unsqueeze(-1)
    states = _rollout_states(lambda s, a: P.pendulum_step(s, a, WALL), s0, 100, push)
    assert not _crossed_wall(states[:, :-1], states[:, 1:]).any()


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_hitting_the_wall_reverses_the_velocity(side):
    speeds = torch.linspace(2.0, 12.0, 11)
    s = _state(torch.full_like(speeds, WALL + side * 1e-3), -side * speeds)
    nxt = P.pendulum_step(s, torch.zeros(11, 1), WALL)
    assert (torch.sign(nxt[:, 2]) == side).all(), "the velocity must point away from the wall after the hit"
    # the speed is kept up to what gravity changes within one step (g·dt ≈ 0.2)
    assert ((nxt[:, 2].abs() - speeds).abs() < 0.25).all()
    assert (torch.sign(_offset_from_wall(nxt, WALL)) == side).all()
    # the same states without the wall keep going through it
    free = P.pendulum_step(s, torch.zeros(11, 1))
    assert (torch.sign(free[:, 2]) == -side).all()
    assert _crossed_wall(s, free).all()


def test_no_wall_effect_far_from_the_wall():
    s = _state(torch.full((5,), WALL + math.pi), torch.linspace(-3, 3, 5))  # the opposite side of the circle
    a = torch.zeros(5, 1)
    torch.testing.assert_close(P.pendulum_step(s, a, WALL), P.pendulum_step(s, a))


@pytest.mark.parametrize("task_name", ["pendulum_cont", "pendulum_disc"])
def test_true_dynamics_equals_env_step(task_name):
    task = get_task(task_name)
    env = task.make_env(256, seed=0)
    g = torch.Generator().manual_seed(5)
    # random states, half of them right next to the wall and moving towards it
    theta = torch.rand(256, generator=g) * 2 * math.pi
    theta[:128] = WALL + (torch.rand(128, generator=g) - 0.5) * 0.1
    omega = torch.randn(256, generator=g) * 4
    omega[:128] = -torch.sign(theta[:128] - WALL) * 6
    s = _state(theta, omega)
    a = (torch.rand(256, 1, generator=g) * 2 - 1) * 4
    td = env.reset()
    td["observation"], td["state"], td["action"] = s, s.clone(), a
    out = env.step(td)
    torch.testing.assert_close(out["next", "observation"], task.true_dynamics(s, a), rtol=0, atol=0)
    torch.testing.assert_close(out["next", "observation"], env.base_env.true_dynamics(s, a), rtol=0, atol=0)
    # and through whole rollouts
    r = env.rollout(50, make_pendulum_expert(), break_when_any_done=False)
    torch.testing.assert_close(r["next", "observation"], task.true_dynamics(r["observation"], r["action"]), rtol=0, atol=0)
    if task_name == "pendulum_disc":
        assert not torch.allclose(task.true_dynamics(s, a)[:128], P.pendulum_step(s, a)[:128])


def test_set_seed_matches_the_constructor_seed():
    env = P.PendulumSwingupEnv(3, seed=1)
    env.set_seed(5)
    torch.testing.assert_close(env.reset()["observation"], P.PendulumSwingupEnv(3, seed=5).reset()["observation"])


def test_unseeded_env_leaves_the_global_rng_alone():
    torch.manual_seed(0)
    expected = torch.rand(3)
    torch.manual_seed(0)
    P.PendulumSwingupEnv(2)
    assert torch.equal(torch.rand(3), expected)
