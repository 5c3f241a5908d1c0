"""The batched quadrotor: specs, integrator sanity, motor geometry, true dynamics, resets, gate, expert."""
from __future__ import annotations

import math

from functools import partial

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from ccil_rl.domains.drone import tracking_success
from ccil_rl.envs import drone as D
from ccil_rl.experts.drone import MIXER, make_drone_expert, pid_rpm
from ccil_rl.tasks import get_task

TASKS = ("drone_hover", "drone_circle", "drone_flythrough")


def _obs(n: int, *, z: float = 1.0, dtype=torch.float64) -> torch.Tensor:
    """Level drones at rest at height ``z``."""
    obs = torch.zeros(n, D.OBS_DIM, dtype=dtype)
    obs[:, 2] = z
    obs[:, 6] = 1.0
    return obs


def _roll(obs: torch.Tensor, action: torch.Tensor, steps: int) -> torch.Tensor:
    for _ in range(steps):
        obs = D.drone_step(obs, action)
    return obs


def _random_flight_obs(n: int, generator: torch.Generator) -> torch.Tensor:
    obs = _obs(n, dtype=torch.float32)
    obs[:, D.POS] = torch.rand(n, 3, generator=generator) * torch.tensor([2.0, 2.0, 1.0]) + torch.tensor([-1.0, -1.0, 0.2])
    quat = torch.randn(n, 4, generator=generator) * torch.tensor([0.1, 0.1, 0.5, 0.0]) + torch.tensor([0.0, 0.0, 0.0, 1.0])
    obs[:, D.QUAT] = quat / quat.norm(dim=-1, keepdim=True)
    obs[:, D.RPY] = D.matrix_to_rpy(D.quat_to_matrix(obs[:, D.QUAT]))
    obs[:, D.VEL] = torch.randn(n, 3, generator=generator) * 0.5
    obs[:, D.ANG_VEL] = torch.randn(n, 3, generator=generator)
    obs[:, D.PHASE] = torch.rand(n, 1, generator=generator)
    return obs


@pytest.mark.parametrize("task_name", TASKS)
def test_check_env_specs_and_task_spec(task_name):
    task = get_task(task_name)
    env = task.make_env(3, seed=0)
    check_env_specs(env)
    assert tuple(env.batch_size) == (3,)
    assert task.obs_dim == D.OBS_DIM == env.observation_spec["observation"].shape[-1]
    assert task.action_dim == D.ACTION_DIM == env.action_spec.shape[-1]
    assert task.horizon == D.EPISODE_STEPS == 4800
    assert float(env.action_spec.space.low.min()) == -1.0 and float(env.action_spec.space.high.max()) == 1.0


def test_constants_and_action_map():
    assert D.HOVER_RPM == pytest.approx(math.sqrt(0.027 * 9.8 / (4 * 3.16e-10)))
    assert D.MAX_RPM == pytest.approx(1.5 * D.HOVER_RPM)
    a = torch.tensor([-2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 3.0], dtype=torch.float64)
    rpm = D.rpm_from_action(a)
    expected = [0.0, 0.0, 0.5 * D.HOVER_RPM, D.HOVER_RPM, 1.25 * D.HOVER_RPM, D.MAX_RPM, D.MAX_RPM]
    torch.testing.assert_close(rpm, torch.tensor(expected, dtype=torch.float64))
    torch.testing.assert_close(D.action_from_rpm(rpm[1:-1]), a[1:-1])


def test_free_fall_matches_the_integrator_and_the_parabola():
    n, steps = 4, 240
    obs = _obs(n, z=20.0)
    obs[:, D.VEL] = torch.tensor([0.3, -0.2, 0.0], dtype=torch.float64)
    out = _roll(obs, -torch.ones(n, 4, dtype=torch.float64), steps)
    t = steps * D.DT
    # velocity is exact; position is semi-implicit Euler's z0 − g·dt²·n(n+1)/2, g·dt·t/2 below the parabola
    torch.testing.assert_close(out[:, D.VEL], torch.tensor([[0.3, -0.2, -D.G * t]] * n, dtype=torch.float64))
    z_euler = 20.0 - D.G * D.DT**2 * steps * (steps + 1) / 2
    torch.testing.assert_close(out[:, 2], torch.full((n,), z_euler, dtype=torch.float64))
    below = (20.0 - 0.5 * D.G * t**2) - out[:, 2]
    torch.testing.assert_close(below, torch.full((n,), 0.5 * D.G * D.DT * t, dtype=torch.float64))
    torch.testing.assert_close(out[:, :2], torch.tensor([[0.3 * t, -0.2 * t]] * n, dtype=torch.float64))
    # horizontal momentum kept, attitude untouched; mechanical energy off by Euler's −½·m·g²·dt·t only
    torch.testing.assert_close(out[:, D.QUAT], obs[:, D.QUAT])
    energy = lambda o: 0.5 * D.MASS * (o[:, D.VEL] ** 2).sum(-1) + D.MASS * D.G * o[:, 2]
    drift = energy(out) - energy(obs)
    torch.testing.assert_close(drift, torch.full((n,), -0.5 * D.MASS * D.G**2 * D.DT * t, dtype=torch.float64))


@pytest.mark.parametrize("dtype,tol", [(torch.float32, 1e-4), (torch.float64, 1e-10)])
def test_hover_rpm_is_an_equilibrium(dtype, tol):
    obs = _obs(8, z=0.5, dtype=dtype)
    out = _roll(obs, torch.zeros(8, 4, dtype=dtype), 2 * D.CONTROL_HZ)
    assert (out[:, :D.LAST_ACTION.start] - obs[:, :D.LAST_ACTION.start]).abs().max() < tol
    torch.testing.assert_close(out[:, D.PHASE], torch.full((8, 1), 480 / 4800, dtype=dtype))


def test_torque_free_rotation_keeps_energy_and_angular_momentum():
    g = torch.Generator().manual_seed(0)
    n = 64
    obs = _obs(n, z=50.0)
    omega = torch.randn(n, 3, generator=g, dtype=torch.float64)
    obs[:, D.ANG_VEL] = 5.0 * omega / omega.norm(dim=-1, keepdim=True)
    inertia = torch.tensor(D.INERTIA, dtype=torch.float64)

    def invariants(o):
        rot = D.quat_to_matrix(o[:, D.QUAT])
        body = (o[:, D.ANG_VEL].unsqueeze(-2) @ rot).squeeze(-2)
        momentum = (rot @ (inertia * body).unsqueeze(-1)).squeeze(-1)
        return 0.5 * (inertia * body**2).sum(-1), momentum

    # equal motor speeds: thrust but no torque
    out = _roll(obs, torch.zeros(n, 4, dtype=torch.float64), D.CONTROL_HZ)
    (e0, l0), (e1, l1) = invariants(obs), invariants(out)
    assert ((l1 - l0).norm(dim=-1) / l0.norm(dim=-1)).max() < 1e-10  # exact, up to rounding
    assert ((e1 - e0) / e0).abs().max() < 0.01  # first order: 0.6% per second at 5 rad/s
    torch.testing.assert_close(out[:, D.QUAT].norm(dim=-1), torch.ones(n, dtype=torch.float64))
    # and the attitude really turned
    assert (out[:, D.QUAT] - obs[:, D.QUAT]).abs().max() > 0.5


def test_a_drone_spun_up_by_constant_commands_stays_finite():
    """Explicit Euler on the gyroscopic term diverges within a second here; the momentum update does not."""
    g = torch.Generator().manual_seed(0)
    obs = _obs(256, z=1e5, dtype=torch.float32)
    out = _roll(obs, torch.rand(256, 4, generator=g) * 2 - 1, 5 * D.CONTROL_HZ)
    assert torch.isfinite(out).all()
    assert out[:, D.ANG_VEL].abs().max() > 100  # it really spins


def test_constant_body_rate_turns_the_quaternion_exactly():
    obs = _obs(1, z=50.0)
    obs[:, D.ANG_VEL] = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)
    out = _roll(obs, torch.zeros(1, 4, dtype=torch.float64), D.CONTROL_HZ)
    torch.testing.assert_close(out[0, D.RPY], torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64))
    torch.testing.assert_close(out[0, D.QUAT], torch.tensor([0.0, 0.0, math.sin(0.5), math.cos(0.5)], dtype=torch.float64))


def test_rotation_helpers():
    g = torch.Generator().manual_seed(1)
    rpy = (torch.rand(100, 3, generator=g, dtype=torch.float64) - 0.5) * torch.tensor([6.0, 3.0, 6.0], dtype=torch.float64)
    cr, cp, cy = (0.5 * rpy).cos().unbind(-1)
    sr, sp, sy = (0.5 * rpy).sin().unbind(-1)
    quat = torch.stack((sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                        cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy), dim=-1)
    rot = D.quat_to_matrix(quat)
    torch.testing.assert_close(rot @ rot.transpose(-1, -2), torch.eye(3, dtype=torch.float64).expand(100, 3, 3))
    torch.testing.assert_close(D.matrix_to_rpy(rot), rpy)
    # the product composes rotations
    p = quat.roll(1, 0)
    torch.testing.assert_close(D.quat_to_matrix(D.quat_multiply(quat, p)), rot @ D.quat_to_matrix(p))


@pytest.mark.parametrize("motors,axis", [((2, 3), 0), ((1, 2), 1), ((1, 3), 2)])
def test_motor_geometry_matches_the_expert_mixer(motors, axis):
    """Speeding up a pair of motors turns the drone about the axis the PID mixer expects."""
    action = torch.zeros(1, 4, dtype=torch.float64)
    action[0, list(motors)] = 0.1
    out = D.drone_step(_obs(1), action)
    rate = out[0, D.ANG_VEL]
    assert rate[axis] > 0
    assert (rate.abs() > 1e-12).sum() == 1
    # the mixer column of that axis raises exactly those motors
    column = torch.tensor(MIXER, dtype=torch.float64)[:, axis]
    assert set(torch.nonzero(column > 0).flatten().tolist()) == set(motors)


def test_ground_stops_a_falling_drone():
    obs = _obs(3, z=0.3)
    out = obs
    heights = []
    for _ in range(D.CONTROL_HZ):
        out = D.drone_step(out, -torch.ones(3, 4, dtype=torch.float64))
        heights.append(out[:, 2])
    assert torch.stack(heights).min() >= D.GROUND_Z
    torch.testing.assert_close(out[:, 2], torch.full((3,), D.GROUND_Z, dtype=torch.float64))
    assert (out[:, D.VEL] == 0).all() and (out[:, D.ANG_VEL] == 0).all()
    # full throttle lifts it off again
    up = _roll(out, torch.ones(3, 4, dtype=torch.float64), 24)
    assert (up[:, 2] > D.GROUND_Z + 1e-3).all()


@pytest.mark.parametrize("task_name", TASKS)
def test_true_dynamics_equals_env_step(task_name):
    task = get_task(task_name)
    env = task.make_env(128, seed=0)
    g = torch.Generator().manual_seed(5)
    s = _random_flight_obs(128, g)
    a = torch.rand(128, 4, generator=g) * 2.4 - 1.2
    td = env.reset()
    td["observation"], td["state"], td["action"] = s, s.clone(), a
    out = env.step(td)
    torch.testing.assert_close(out["next", "observation"], task.true_dynamics(s, a), rtol=0, atol=0)
    torch.testing.assert_close(out["next", "observation"], env.base_env.true_dynamics(s, a), rtol=0, atol=0)
    # through a rollout of the noisy-execution expert: the env ran the applied action, the label is the clean one
    r = env.rollout(40, task.make_expert(), break_when_any_done=False)
    torch.testing.assert_close(r["next", "observation"], task.true_dynamics(r["observation"], r["applied_action"]), rtol=0, atol=0)
    assert not torch.equal(r["action"], r["applied_action"])
    label_gap = r["next", "observation"] - task.true_dynamics(r["observation"], r["action"])
    assert label_gap.abs().max() < 1e-4


def test_reward_is_the_post_step_tracking_error():
    env = D.make_drone_env("circle", 16, seed=2)
    td = env.reset()
    td["action"] = torch.rand(16, 4) * 0.2 - 0.1
    out = env.step(td)
    nxt = out["next"]
    phase = td["observation"][:, D.PHASE] + 1 / D.EPISODE_STEPS
    target = D.target_position(D.COURSES["circle"], td["course"], phase)
    torch.testing.assert_close(nxt["target"], target)
    torch.testing.assert_close(nxt["reward"], -((target - nxt["state"][:, D.POS]) ** 2).sum(-1, keepdim=True))


def test_courses():
    params = torch.tensor([[0.1, 0.2, 0.3, 1.1, -0.8, 0.7, 0.3]])
    line = D.COURSES["hover"]
    at = lambda c, p: D.target_position(c, params, torch.tensor([[p]]))[0]
    torch.testing.assert_close(at(line, 0.0), params[0, :3])
    torch.testing.assert_close(at(line, 0.425), 0.5 * (params[0, :3] + params[0, 3:6]))
    torch.testing.assert_close(at(line, 0.9), params[0, 3:6])
    circle = D.COURSES["circle"]
    torch.testing.assert_close(at(circle, 0.0), params[0, :3] + torch.tensor([0.0, 0.0, 0.1]))
    half = 0.5 / 1.025  # half a turn: the far side of the circle
    torch.testing.assert_close(at(circle, half), params[0, :3] + torch.tensor([0.6, 0.0, 0.1]), atol=1e-6, rtol=0)


def test_seeded_resets_and_rollouts_are_reproducible():
    first = D.make_drone_env("hover", 8, seed=3)
    a, b = first.reset(), D.make_drone_env("hover", 8, seed=3).reset()
    c = D.make_drone_env("hover", 8, seed=4).reset()
    for key in ("observation", "course", "target"):
        assert torch.equal(a[key], b[key])
    assert not torch.allclose(a["observation"], c["observation"])
    assert not torch.allclose(first.reset()["observation"], a["observation"])  # the reset stream moves on
    r1 = D.make_drone_env("flythrough", 4, seed=7).rollout(30, make_drone_expert(0.1, seed=1), break_when_any_done=False)
    r2 = D.make_drone_env("flythrough", 4, seed=7).rollout(30, make_drone_expert(0.1, seed=1), break_when_any_done=False)
    assert torch.equal(r1["next", "observation"], r2["next", "observation"])
    assert torch.equal(r1["action"], r2["action"])


def test_batched_step_equals_one_drone_at_a_time():
    g = torch.Generator().manual_seed(9)
    s = _random_flight_obs(32, g)
    a = torch.rand(32, 4, generator=g) * 2 - 1
    batched = D.drone_step(s, a)
    single = torch.cat([D.drone_step(s[i : i + 1], a[i : i + 1]) for i in range(32)])
    torch.testing.assert_close(batched, single, rtol=0, atol=1e-6)
    # any leading batch shape
    torch.testing.assert_close(D.drone_step(s.view(4, 8, -1), a.view(4, 8, -1)).view(32, -1), batched)


def test_reset_distribution():
    td = D.make_drone_env("flythrough", 4000, seed=0).reset()
    obs, course = td["observation"], td["course"]
    torch.testing.assert_close(obs[:, D.POS].mean(0), torch.tensor(D.INIT_POSITION), atol=2e-4, rtol=0)
    torch.testing.assert_close(obs[:, D.POS].std(0), torch.full((3,), D.POSITION_NOISE), atol=2e-4, rtol=0)
    torch.testing.assert_close(obs[:, D.VEL].std(0), torch.full((3,), D.VELOCITY_NOISE), atol=4e-4, rtol=0)
    torch.testing.assert_close(obs[:, D.ANG_VEL].std(0), torch.full((3,), D.VELOCITY_NOISE), atol=4e-4, rtol=0)
    assert (obs[:, D.QUAT] == torch.tensor([0.0, 0.0, 0.0, 1.0])).all()
    assert (obs[:, D.LAST_ACTION] == 0).all() and (obs[:, D.PHASE] == 0).all()
    torch.testing.assert_close(course[:, :3], obs[:, D.POS])
    torch.testing.assert_close(course[:, 3:6].mean(0), torch.tensor([0.0, -1.8, 0.45]), atol=2e-4, rtol=0)
    torch.testing.assert_close(td["target"], obs[:, D.POS])


def test_truncation_and_phase():
    env = D.make_drone_env("hover", 2, seed=0, max_steps=7)
    r = env.rollout(7, make_drone_expert(), break_when_any_done=False)
    assert r["next", "truncated"][:, -1].all() and not r["next", "truncated"][:, :-1].any()
    assert not r["next", "terminated"].any()
    torch.testing.assert_close(r["next", "observation"][:, :, D.PHASE].squeeze(-1), torch.arange(1, 8).expand(2, 7) / 4800.0)


def test_gate_geometry():
    points = torch.tensor([
        [0.0, -1.0, 0.3],  # the middle of the opening
        [0.3, -1.0, 0.2],  # inside a post
        [0.21, -1.0, 0.3],  # the rotor disc reaches the post's inner face at x = 0.275
        [0.22, -1.0, 0.3],
        [0.3, -1.0 + 0.025 + 0.061, 0.2],  # just in front of the post
        [0.0, -1.0, 0.58],  # grazing the top bar
        [0.0, -1.0, 0.6],  # above it
        [0.0, 0.0, 0.3],  # far from the gate
    ])
    expected = [False, True, False, True, False, True, False, False]
    assert D.gate_collision(points).tolist() == expected


def test_touching_the_gate_ends_the_episode():
    env = D.make_drone_env("flythrough", 2, seed=0)
    td = env.reset()
    s = _obs(2, z=0.3, dtype=torch.float32)
    s[:, D.POS] = torch.tensor([[0.15, -1.0, 0.3], [0.0, -0.5, 0.3]])
    s[:, D.VEL] = torch.tensor([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    td["observation"], td["state"] = s, s.clone()
    steps_to_contact = math.ceil((0.275 - D.COLLISION_RADIUS - 0.15) / (1.0 * D.DT))
    terminated = []
    for _ in range(steps_to_contact + 2):
        td["action"] = torch.zeros(2, 4)
        td = env.step(td)
        terminated.append(td["next", "terminated"].squeeze(-1))
        td = td["next"].exclude("reward", "done", "terminated", "truncated")
    terminated = torch.stack(terminated)
    first = int(torch.nonzero(terminated[:, 0])[0])
    assert steps_to_contact - 1 <= first <= steps_to_contact
    assert not terminated[:, 1].any()
    # the same flight without a gate goes on
    hover_env = D.make_drone_env("hover", 2, seed=0)
    td = hover_env.reset()
    td["observation"], td["state"], td["action"] = s, s.clone(), torch.zeros(2, 4)
    for _ in range(steps_to_contact + 2):
        out = hover_env.step(td)
        assert not out["next", "terminated"].any()
        td = out["next"].exclude("reward", "done", "terminated", "truncated")
        td["action"] = torch.zeros(2, 4)


def test_expert_is_stateless_and_writes_clean_and_applied_actions():
    env = D.make_drone_env("circle", 5, seed=0)
    td = env.reset()
    noisy = make_drone_expert(0.1, seed=0)(td.clone())
    clean = make_drone_expert()(td.clone())
    assert torch.equal(noisy["action"], clean["action"])
    gap = D.rpm_from_action(noisy["applied_action"]) - D.rpm_from_action(noisy["action"])
    assert 0 < gap.abs().max() < 1.0
    torch.testing.assert_close(D.action_from_rpm(pid_rpm(td["observation"], td["target"])), clean["action"])
    assert "applied_action" not in clean.keys()


def test_bad_inputs():
    with pytest.raises(ValueError, match=r"\[\.\.\., 21\]"):
        D.drone_step(torch.zeros(2, 20), torch.zeros(2, 4))
    with pytest.raises(ValueError, match="task must be one of"):
        D.make_drone_env("loop")
    with pytest.raises(ValueError, match="non-negative"):
        make_drone_expert(-1.0)


def _expert_success(task_name: str, episodes: int) -> torch.Tensor:
    task = get_task(task_name)
    env = task.make_env(episodes, seed=11)
    with torch.no_grad():
        r = env.rollout(task.horizon, task.make_expert(), break_when_any_done=False)
    assert r.shape == (episodes, task.horizon) and r["next", "truncated"][:, -1].all()
    return task.success_fn(r)


def test_expert_flies_through_the_gate():
    assert _expert_success("drone_flythrough", 4).all()


@pytest.mark.slow
@pytest.mark.parametrize("task_name", ["drone_hover", "drone_circle"])
def test_expert_succeeds(task_name):
    assert _expert_success(task_name, 4).all()


def _synthetic_rollout(position: torch.Tensor, target: torch.Tensor, terminated: torch.Tensor) -> TensorDict:
    b, t = position.shape[:2]
    state = torch.zeros(b, t, D.OBS_DIM)
    state[..., D.POS] = position
    truncated = torch.zeros(b, t, 1, dtype=torch.bool)
    truncated[:, -1] = True
    done = terminated | truncated
    return TensorDict(
        {"next": {"state": state, "target": target, "terminated": terminated, "truncated": truncated, "done": done}},
        batch_size=[b, t],
    )


def test_success_criterion():
    t = 50
    line = torch.stack((torch.zeros(t), torch.linspace(0.0, -1.8, t), torch.full((t,), 0.3)), dim=-1)
    target = line.expand(5, t, 3).clone()
    position = target.clone()
    position[1, :, 0] += 0.2  # tracks 20 cm off
    position[2, -1, 0] += 0.5  # fine until it drifts off at the end
    position[3, :, 0] += 0.35  # steady 35 cm off: goes around the gate post (and tracks badly)
    terminated = torch.zeros(5, t, 1, dtype=torch.bool)
    terminated[4, 20:] = True  # hits the gate; later steps belong to the next episode
    rollout = _synthetic_rollout(position, target, terminated)
    hover = get_task("drone_hover").success_fn
    assert hover(rollout).tolist() == [True, False, False, False, False]
    fly = get_task("drone_flythrough").success_fn
    assert fly(rollout).tolist() == [True, False, False, False, False]
    # going around the gate fails even with a loose tolerance; flying through it passes
    loose = partial(tracking_success, tolerance=1.0, gate=True)(rollout)
    assert loose.tolist() == [True, True, True, False, False]


def test_without_progress_the_policy_sees_the_first_20_values_of_the_same_flight():
    """``task.observe_progress=false`` hides τ and changes nothing else: same states, rewards and success."""
    from ccil_rl.domains.drone import drone_variant

    full, short = get_task("drone_flythrough"), drone_variant("drone_flythrough", observe_progress=False)
    assert (full.obs_dim, short.obs_dim) == (21, 20) and short.divergence_reward == full.divergence_reward
    expert = make_drone_expert()
    a = full.make_env(3, 7).rollout(300, expert, break_when_any_done=False)
    b = short.make_env(3, 7).rollout(300, expert, break_when_any_done=False)
    check_env_specs(short.make_env(2, 0))
    assert torch.equal(b["observation"], a["observation"][..., :20])
    assert torch.equal(b["next", "state"], a["next", "state"]) and torch.equal(b["next", "reward"], a["next", "reward"])
    assert torch.equal(short.success_fn(b), full.success_fn(a))


def test_the_true_dynamics_without_progress_is_the_drone_step_of_the_first_20_values():
    g = torch.Generator().manual_seed(3)
    obs, action = _random_flight_obs(64, g), torch.rand(64, 4, generator=g) * 2 - 1
    step = D.drone_step_without_progress(obs[:, :20], action)
    assert torch.equal(step, D.drone_step(obs, action)[:, :20])
    with pytest.raises(ValueError, match=r"\[\.\.\., 20\]"):
        D.drone_step_without_progress(obs, action)


def test_noisier_demonstrations_stray_further_and_keep_the_experts_clean_command_as_label():
    """``task.actuation_noise_rpm``: the expert executes noisier RPMs, the recorded action is still its command."""
    from ccil_rl.data.demos import collect_demonstrations
    from ccil_rl.domains.drone import drone_variant
    from ccil_rl.experts.drone import RELEASE_ACTUATION_NOISE_RPM

    release, noisy = get_task("drone_hover"), drone_variant("drone_hover", actuation_noise_rpm=100.0)
    assert drone_variant("drone_hover").make_expert.args == (RELEASE_ACTUATION_NOISE_RPM,)
    spread = {}
    for name, task in (("release", release), ("noisy", noisy)):
        demos = collect_demonstrations(task.make_env(3, 0), task.make_expert(), 3, 800)
        velocity = demos["observation"].reshape(3, 800, -1)[:, 400:, D.VEL]  # after the reset transient
        spread[name] = float(velocity.std(0).mean())  # across episodes, step by step
        targets = task.make_env(3, 0).reset()["target"]  # the first step's target is the start's
        first = demos["observation"][::800]
        expected = make_drone_expert()(TensorDict({"observation": first, "target": targets}, [3]))["action"]
        torch.testing.assert_close(demos["action"][::800], expected)  # labelled with the clean command
    assert spread["noisy"] > 3 * spread["release"]
