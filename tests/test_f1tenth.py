"""The F1TENTH simulator: vehicle model, track, LiDAR, collisions, env contract, expert and task spec."""
from __future__ import annotations

import math

import pytest
import torch
from torchrl.envs.utils import check_env_specs

from ccil_rl.envs import f1tenth as F
from ccil_rl.experts.f1tenth import make_f1tenth_expert
from ccil_rl.tasks import get_task


def _reference_derivative(x: list[float], steer_vel: float, accel: float) -> list[float]:
    """The CommonRoad single-track equations written out term by term (inputs already constrained)."""
    _, _, delta, v, psi, r, beta = x
    lwb = F.LF + F.LR
    if v < F.KINEMATIC_BELOW:
        return [v * math.cos(psi), v * math.sin(psi), steer_vel, accel, v / lwb * math.tan(delta),
                accel / lwb * math.tan(delta) + v / (lwb * math.cos(delta) ** 2) * steer_vel, 0.0]
    g, mu, m, iz, h = F.GRAVITY, F.MU, F.MASS, F.I_Z, F.H_COG
    front, rear = g * F.LR - accel * h, g * F.LF + accel * h
    r_dot = (-mu * m / (v * iz * lwb) * (F.LF**2 * F.C_SF * front + F.LR**2 * F.C_SR * rear) * r
             + mu * m / (iz * lwb) * (F.LR * F.C_SR * rear - F.LF * F.C_SF * front) * beta
             + mu * m / (iz * lwb) * F.LF * F.C_SF * front * delta)
    beta_dot = ((mu / (v**2 * lwb) * (F.C_SR * rear * F.LR - F.C_SF * front * F.LF) - 1) * r
                - mu / (v * lwb) * (F.C_SR * rear + F.C_SF * front) * beta
                + mu / (v * lwb) * F.C_SF * front * delta)
    return [v * math.cos(psi + beta), v * math.sin(psi + beta), steer_vel, accel, r, r_dot, beta_dot]


def _corridor(half_width: float = 1.0, length: float = 60.0, res: float = 0.05) -> F.GridMap:
    """A straight corridor along x, closed at both ends, with the walls' inner faces on cell edges."""
    margin = 0.5
    w, h = round((length + 2 * margin) / res), round(2 * (half_width + margin) / res)
    x0, y0 = -margin, -(half_width + margin)
    xc = x0 + (torch.arange(w, dtype=torch.float64) + 0.5) * res
    yc = y0 + (torch.arange(h, dtype=torch.float64) + 0.5) * res
    clearance = torch.minimum(half_width - yc.abs().unsqueeze(1), torch.minimum(xc, length - xc).unsqueeze(0))
    return F.GridMap.from_clearance(clearance, (x0, y0), res)


def _state(x=0.0, y=0.0, yaw=0.0, v=0.0, delta=0.0, yaw_rate=0.0, beta=0.0) -> torch.Tensor:
    return torch.tensor([[x, y, delta, v, yaw, yaw_rate, beta]])


# ------------------------------------------------------------------------------------------ vehicle
def test_derivative_matches_the_written_out_equations():
    g = torch.Generator().manual_seed(0)
    n = 64
    state = torch.zeros(n, 7, dtype=torch.float64)
    state[:, :2] = torch.randn(n, 2, generator=g, dtype=torch.float64)
    state[:, 2] = (torch.rand(n, generator=g, dtype=torch.float64) * 2 - 1) * 0.4
    state[:, 3] = torch.rand(n, generator=g, dtype=torch.float64) * 12 - 1  # kinematic and dynamic regimes
    state[:, 4] = torch.rand(n, generator=g, dtype=torch.float64) * 6
    state[:, 5] = torch.randn(n, generator=g, dtype=torch.float64)
    state[:, 6] = torch.randn(n, generator=g, dtype=torch.float64) * 0.1
    steer_vel = (torch.rand(n, generator=g, dtype=torch.float64) * 2 - 1) * 3.2
    accel = (torch.rand(n, generator=g, dtype=torch.float64) * 2 - 1) * 5
    ours = F.vehicle_derivative(state, steer_vel, accel)
    rows = zip(state.tolist(), steer_vel.tolist(), accel.tolist())
    ref = torch.tensor([_reference_derivative(s, u, a) for s, u, a in rows], dtype=torch.float64)
    torch.testing.assert_close(ours, ref, rtol=1e-5, atol=1e-5)


def test_controller_and_constraints():
    s = _state(v=3.0, delta=0.1)
    sv, acc = F.low_level_control(torch.tensor([[0.3, 5.0]]), s)
    assert float(sv) == pytest.approx(F.STEER_VEL_MAX) and float(acc) == pytest.approx(10 * F.A_MAX / F.V_MAX * 2.0)
    sv, acc = F.low_level_control(torch.tensor([[0.1 + 5e-5, 1.0]]), s)
    assert float(sv) == 0.0 and float(acc) == pytest.approx(10 * F.A_MAX / 5.0 * -2.0)
    # at the steering stop the steering velocity is cut; above v_switch acceleration is capped
    sv, acc = F.constrain_inputs(_state(v=10.0, delta=F.STEER_MAX), torch.tensor([3.2]), torch.tensor([50.0]))
    assert float(sv) == 0.0 and float(acc) == pytest.approx(F.A_MAX * F.V_SWITCH / 10.0)


def test_straight_line_from_rest():
    yaw = 0.7
    s = _state(x=1.0, y=2.0, yaw=yaw)
    action = torch.tensor([[0.0, 4.0]])
    for _ in range(300):  # 3 s
        s = F.physics_step(s, action)
    x, y, delta, v, psi, r, beta = s[0].tolist()
    assert v == pytest.approx(4.0, abs=1e-3)
    assert delta == 0.0 and r == 0.0 and beta == 0.0 and psi == pytest.approx(yaw)
    travelled = math.hypot(x - 1.0, y - 2.0)
    assert math.atan2(y - 2.0, x - 1.0) == pytest.approx(yaw, abs=1e-5)
    assert 9.0 < travelled < 12.0  # 3 s at up to 4 m/s, minus the run-up


@pytest.mark.parametrize("speed,steer,low,high", [(1.0, 0.2, 0.98, 1.03), (6.0, 0.1, 1.1, 1.6)])
def test_steady_turn_radius_against_the_kinematic_limit(speed, steer, low, high):
    """Slow turns follow the kinematic radius L/tan δ; fast ones understeer (lr·C_Sr > lf·C_Sf)."""
    s = _state(v=speed, delta=steer)
    action = torch.tensor([[steer, speed]])
    for _ in range(400):
        s = F.physics_step(s, action)
    v, r = float(s[0, 3]), float(s[0, 5])
    assert v == pytest.approx(speed, abs=1e-4)
    radius = v / r
    kinematic = F.WHEELBASE / math.tan(steer)
    assert low * kinematic < radius < high * kinematic


def test_physics_is_finite_under_random_commands():
    g = torch.Generator().manual_seed(1)
    n = 512
    s = torch.zeros(n, 7)
    s[:, 3] = torch.rand(n, generator=g) * 6
    for t in range(200):
        if t % 20 == 0:
            a = torch.stack(((torch.rand(n, generator=g) * 2 - 1) * 0.42, torch.rand(n, generator=g) * 12 - 5), -1)
        s = F.physics_step(s, F.clip_action(a))
    assert torch.isfinite(s).all()
    assert (s[:, 3] >= F.V_MIN - 1e-3).all() and (s[:, 3] <= F.V_MAX + 1e-3).all()


# -------------------------------------------------------------------------------------- track, LiDAR
def test_track_geometry():
    track = F.make_track()
    assert track.name == F.DEFAULT_TRACK and 95 < track.length < 100
    line = track.centreline
    assert (torch.roll(line, -1, 0) - line).norm(dim=-1).max() < 1.5 * track.spacing  # closed, evenly spaced
    grid = track.grid
    free_area = (~grid.occupancy).sum() * grid.resolution**2
    assert float(free_area) == pytest.approx(track.length * 2 * track.half_width, rel=0.03)
    assert not grid.is_wall(line).any()
    normal = torch.stack((-track.heading.sin(), track.heading.cos()), -1)
    for side in (1.0, -1.0):
        assert not grid.is_wall(line + side * (track.half_width - 0.1) * normal).any()
        assert grid.is_wall(line + side * (track.half_width + 0.1) * normal).all()
    # the nearest-centreline lookup against brute force
    g = torch.Generator().manual_seed(0)
    idx = torch.randint(line.shape[0], (200,), generator=g)
    pts = line[idx] + (torch.rand(200, 1, generator=g) * 1.6 - 0.8) * normal[idx]
    brute = torch.cdist(pts, line).min(-1).values
    found = (pts - line[track.nearest_index(pts)]).norm(dim=-1)
    assert (found - brute).abs().max() < 0.06


def test_unknown_track_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown track 'nope'"):
        F.make_track("nope")


def test_lidar_in_a_straight_corridor():
    half_width, y = 1.0, 0.3
    grid = _corridor(half_width)
    state = _state(x=30.0, y=y, yaw=0.0)
    ranges = F.scan(state, grid)[0].double()
    angles = F.beam_angles(torch.float64)
    assert ranges.shape == (F.NUM_BEAMS,)
    sin, cos = angles.sin(), angles.cos()
    side = torch.where(sin > 0, (half_width - y) / sin.abs(), (half_width + y) / sin.abs())
    end = torch.where(cos > 0, 30.0 / cos.abs(), 30.0 / cos.abs())
    expected = torch.minimum(torch.minimum(side, end), torch.tensor(F.MAX_RANGE, dtype=torch.float64))
    capped = expected >= F.MAX_RANGE - 1e-9
    assert capped.any() and (~capped).sum() > 50
    assert (ranges[capped] == F.MAX_RANGE).all()
    # within a grid cell across the wall
    assert ((ranges - expected)[~capped] * sin[~capped].abs()).abs().max() < 1.5 * grid.resolution
    # a 90° turn of the car turns the scan with it
    turned = F.scan(_state(x=30.0, y=0.0, yaw=math.pi / 2), grid)[0]
    straight_ahead = int((angles.abs()).argmin())
    assert float(turned[straight_ahead]) == pytest.approx(half_width, abs=0.08)


def test_lidar_beams_match_f1tenth_downsampling():
    angles = F.beam_angles(torch.float64)
    assert angles.shape == (60,)
    assert float(angles[0]) == pytest.approx(-F.LIDAR_FOV / 2)
    assert float(angles[1] - angles[0]) == pytest.approx(18 * F.LIDAR_FOV / 1079)


# ------------------------------------------------------------------------------------------------ env
def test_check_env_specs():
    env = F.make_f1tenth_env(3, seed=0)
    check_env_specs(env)
    assert env.observation_spec["observation"].shape == (3, 62)
    assert env.observation_spec["state"].shape == (3, 7)
    torch.testing.assert_close(env.action_spec.space.low[0], torch.tensor([F.STEER_MIN, F.V_MIN]))
    torch.testing.assert_close(env.action_spec.space.high[0], torch.tensor([F.STEER_MAX, F.V_MAX]))


def test_reset_distribution():
    env = F.F1TenthEnv(500, seed=0)
    td = env.reset()
    state, obs = td["state"], td["observation"]
    track = env.track
    idx = track.nearest_index(state[:, :2])
    offset = (state[:, :2] - track.centreline[idx]).norm(dim=-1)
    assert offset.max() <= F.LATERAL_OFFSET * track.half_width + 0.03
    heading_error = torch.remainder(state[:, 4] - track.heading[idx] + math.pi, 2 * math.pi) - math.pi
    assert heading_error.abs().max() <= F.HEADING_NOISE + 0.05 and heading_error.abs().max() > 0.2
    assert (state[:, 2:4] == 0).all() and (state[:, 5:] == 0).all()
    assert (obs[:, 0] == 0).all() and (obs[:, -1] == 0).all() and (obs[:, 1:61] > 0.3).all()
    assert idx.unique().numel() > 300  # spread over the whole lap


def test_seeded_resets_and_batch_independence():
    a = F.make_f1tenth_env(4, seed=3).reset()["state"]
    assert torch.equal(a, F.make_f1tenth_env(4, seed=3).reset()["state"])
    assert not torch.allclose(a, F.make_f1tenth_env(4, seed=4).reset()["state"])
    env = F.F1TenthEnv(4, seed=1)
    env.set_seed(3)
    assert torch.equal(env.reset()["state"], a)
    # a car's trajectory does not depend on the other cars of its batch
    batch = F.make_f1tenth_env(4, seed=3)
    r4 = batch.rollout(40, make_f1tenth_expert(), break_when_any_done=False)
    single = F.make_f1tenth_env(1, seed=0)
    td = single.reset()
    td["state"] = a[2:3].clone()
    td["observation"] = single.base_env.observe(td["state"])
    r1 = single.rollout(40, make_f1tenth_expert(), tensordict=td, auto_reset=False, break_when_any_done=False)
    torch.testing.assert_close(r1["next", "observation"][0], r4["next", "observation"][2], rtol=0, atol=0)


def test_true_dynamics_equals_the_env_step():
    env = F.make_f1tenth_env(64, seed=0)
    base = env.base_env
    g = torch.Generator().manual_seed(2)
    td = env.reset()
    state = td["state"].clone()
    state[:, 2] = (torch.rand(64, generator=g) * 2 - 1) * 0.4
    state[:, 3] = torch.rand(64, generator=g) * 6
    state[:, 5] = torch.randn(64, generator=g) * 0.5
    action = torch.stack(((torch.rand(64, generator=g) * 2 - 1) * 0.5, torch.rand(64, generator=g) * 8 - 1), -1)
    td["state"], td["observation"], td["action"] = state, base.observe(state), action
    out = env.step(td)
    nxt = base.true_dynamics(state, action)
    torch.testing.assert_close(out["next", "state"], nxt, rtol=0, atol=0)
    torch.testing.assert_close(out["next", "observation"], base.observe(nxt), rtol=0, atol=0)
    r = env.rollout(30, make_f1tenth_expert(), break_when_any_done=False)
    torch.testing.assert_close(r["next", "state"], base.true_dynamics(r["state"], r["action"]), rtol=0, atol=0)
    assert get_task("f1tenth").true_dynamics is None  # no exact map in observation space


def test_collision_ends_the_episode():
    env = F.make_f1tenth_env(2, seed=0)
    base = env.base_env
    track = base.track
    td = env.reset()
    i = 100
    normal = track.heading[i] + math.pi / 2
    state = torch.zeros(2, 7)
    state[:, :2] = track.centreline[i]
    state[0, 4] = normal  # car 0 faces the left wall, 1 m away
    state[1, 4] = track.heading[i]  # car 1 drives along the track
    state[:, 3] = 4.0
    td["state"], td["observation"] = state, base.observe(state)
    td["action"] = torch.tensor([[0.0, 4.0], [0.0, 4.0]])
    for _ in range(10):
        out = env.step(td)
        td = out["next"].clone()
        td["action"] = torch.tensor([[0.0, 4.0], [0.0, 4.0]])
        if out["next", "terminated"][0]:
            break
    assert bool(out["next", "terminated"][0]) and bool(out["next", "done"][0])
    assert not bool(out["next", "terminated"][1])
    obs = out["next", "observation"]
    assert float(obs[0, -1]) == 1.0 and float(obs[1, -1]) == 0.0
    # the impact speed is kept, so the collision penalty applies
    assert float(out["next", "reward"][0]) < -3 * float(obs[0, 0]) < 0
    # a crashed car stays where it is
    crashed = out["next", "state"][:1]
    torch.testing.assert_close(base.true_dynamics(crashed, torch.tensor([[0.3, 10.0]])), crashed, rtol=0, atol=0)


def test_crashed_cars_restart_with_consistent_observations():
    env = F.make_f1tenth_env(4, seed=5)
    base = env.base_env
    hard_left = lambda td: td.set("action", torch.tensor([[F.STEER_MAX, 5.0]]).expand(4, 2).clone())
    r = env.rollout(40, hard_left, break_when_any_done=False)
    crashed = r["next", "terminated"].squeeze(-1)
    assert crashed.any(-1).all()  # every car hits the wall and is restarted
    torch.testing.assert_close(r["observation"], base.observe(r["state"]), rtol=0, atol=0)
    after = torch.nonzero(crashed[:, :-1])
    restarted = r["state"][after[:, 0], after[:, 1] + 1]
    assert (restarted[:, 3] == 0).all()  # at rest at a new start


def test_bad_batch_size_is_a_clear_error():
    with pytest.raises(ValueError, match="num_envs: expected at least one car"):
        F.F1TenthEnv(0)


def test_reward_formula():
    state = _state(v=3.0, delta=0.05)
    nxt = _state(v=4.0, delta=0.1, beta=0.1)
    action = torch.tensor([[0.2, 4.0]])
    v_x, v_y = 4.0 * math.cos(0.1), 4.0 * math.sin(0.1)
    expected = v_x - 0.05 * v_x**2 * math.tan(0.2) - 0.5 * abs(v_y) - 0.1 * abs(0.2 - 0.05)
    r = F.f1tenth_reward(state, action, nxt, torch.tensor([False]))
    assert float(r) == pytest.approx(expected, rel=1e-5)
    crashed = F.f1tenth_reward(state, action, nxt, torch.tensor([True]))
    assert float(crashed) == pytest.approx(expected - 5 * 4.0, rel=1e-5)


# --------------------------------------------------------------------------------------- expert, task
def test_expert_completes_episodes_without_a_crash():
    task = get_task("f1tenth")
    env = task.make_env(3, seed=7)
    r = env.rollout(task.horizon, task.make_expert(), break_when_any_done=False)
    assert r.shape == (3, F.EPISODE_STEPS)
    assert task.success_fn(r).all()
    assert r["next", "truncated"][:, -1].all() and not r["next", "done"][:, :-1].any()
    returns = r["next", "reward"].sum((1, 2))
    assert (returns > 3000).all()  # the release's expert return is 3153
    assert (r["observation"][:, 100:, 0] - 4.0).abs().max() < 0.1
    assert (r["action"][..., 1] == 4.0).all()


def test_success_is_no_crash_in_the_first_episode():
    task = get_task("f1tenth")
    env = task.make_env(2, seed=0)
    r = env.rollout(5, task.make_expert(), break_when_any_done=False)
    r["next", "terminated"][1, 2] = True
    r["next", "done"][1, 2] = True
    assert task.success_fn(r).tolist() == [True, False]


def test_task_spec():
    task = get_task("f1tenth")
    assert task.num_demos == 1 and task.horizon == 800 and task.obs_dim == 62 and task.action_dim == 2
    torch.testing.assert_close(task.action_low, torch.tensor([F.STEER_MIN, F.V_MIN]))
    expert = task.make_expert()
    assert expert.in_keys == ["state"] and expert.out_keys == ["action"]
