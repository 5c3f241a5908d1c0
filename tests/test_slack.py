"""The slack option of DynamicsLoss is paper Eq. 3, and on the discontinuous pendulum it drops the wall bounces.

Eq. 3: ``E[ w·( ‖g(x) − t‖² + λ·max(Lip − L, 0) ) ] + β·E[1 − w]``, the squared error being the squared L2 norm of
the residual error over its dimensions, in the network's normalised coordinates.
"""
from __future__ import annotations

import math

import pytest
import torch
from torch.func import jacrev, vmap

from ccil_rl.data.demos import collect_demonstrations
from ccil_rl.envs import pendulum as P
from ccil_rl.modules.dynamics import ResidualDynamics, make_dynamics_module
from ccil_rl.modules.slack import SlackNetwork
from ccil_rl.objectives.continuity import JacobianPenalty, NoContinuity, SamplingPenalty, Slack
from ccil_rl.objectives.dynamics import DynamicsLoss
from ccil_rl.tasks import get_task

from conftest import REPO_ROOT, make_transitions

N, SIGMA, NUM_SAMPLES, LAMBDA, L, BETA = 64, 0.1, 3, 0.5, 0.1, 0.3


def _total(out):
    return sum(v for k, v in out.items() if k.startswith("loss_"))


def _hand_made(seed: int = 0):
    """A tiny ResidualDynamics and a SlackNetwork whose weights straddle 0.5, with fixed random weights."""
    td = make_transitions(N, seed=seed)
    torch.manual_seed(seed)
    model = ResidualDynamics(3, 1, hidden=(8, 8), activation="tanh").fit_normalization(td)
    slack = SlackNetwork(3, hidden=(8,), init_bias=0.0)
    with torch.no_grad():  # a sizeable error per sample, so the weighting matters
        model.net[-1].weight.mul_(3.0)
        slack.net[-1].weight.mul_(3.0)
        logits = slack.net(model.obs_norm(td["observation"]))
        slack.net[-1].bias.sub_(logits.median())  # about half the batch on either side of w = 0.5
    return td, model, slack


def _by_hand(td, model, slack):
    """Normalised inputs, residual targets, per-dimension squared errors and keep-weights, from the buffers."""
    obs, act, nxt = td["observation"], td["action"], td["next", "observation"]
    z_obs = (obs - model.obs_norm.loc) / model.obs_norm.scale
    x = torch.cat((z_obs, (act - model.action_norm.loc) / model.action_norm.scale), -1)
    target = (nxt - obs - model.residual_norm.loc) / model.residual_norm.scale
    sq = (model.net(x) - target) ** 2
    w = torch.sigmoid(slack.net(z_obs)).squeeze(-1)
    return x, sq, w


def _sampling_violation(model, x, noise):
    ratio = (model.net(x + noise) - model.net(x)).norm(dim=-1) / noise.norm(dim=-1)
    return (ratio - L).clamp_min(0).mean(0)


def _loss(model, slack, penalty, fraction=1.0, power_iterations=2):
    penalties = {
        "none": NoContinuity(),
        "sampling": SamplingPenalty(lipschitz=L, weight=LAMBDA, sigma=SIGMA, num_samples=NUM_SAMPLES, fraction=fraction),
        "jacobian": JacobianPenalty(lipschitz=L, weight=LAMBDA, power_iterations=power_iterations, fraction=fraction),
    }
    return DynamicsLoss(make_dynamics_module(model), continuity=Slack(cost=BETA, penalty=penalties[penalty]), network=slack)


@pytest.mark.parametrize("penalty,fraction", [("none", 1.0), ("sampling", 1.0), ("sampling", 0.25), ("jacobian", 1.0)])
def test_slack_loss_is_paper_eq3_on_a_hand_made_batch(penalty, fraction):
    td, model, slack = _hand_made()
    loss = _loss(model, slack, penalty, fraction=fraction, power_iterations=200)
    torch.manual_seed(7)
    out = loss(td)
    with torch.no_grad():
        x, sq, w = _by_hand(td, model, slack)
        assert 0.05 < float((w > 0.5).float().mean()) < 0.95  # the weights straddle the threshold
        error = sq.sum(-1)  # squared L2 norm over dimensions, not the mean
        violation = torch.zeros(N)
        subset = torch.arange(N)
        torch.manual_seed(7)  # the loss draws, in order: the penalty subset, then the perturbations
        if fraction < 1.0:
            subset = torch.randperm(N)[: round(fraction * N)]
        if penalty == "sampling":
            noise = SIGMA * torch.randn((NUM_SAMPLES, len(subset), 4))
            violation = _sampling_violation(model, x[subset], noise)
        elif penalty == "jacobian":  # exact ‖J_g(x)‖₂; the loss's 200 power iterations converge to it
            jac = vmap(jacrev(model.net))(x)
            violation = (torch.linalg.matrix_norm(jac, ord=2) - L).clamp_min(0)
        eq3 = (w * error).mean() + LAMBDA * (w[subset] * violation).mean() + BETA * (1 - w).mean()
        old = (w * sq.mean(-1)).mean() + LAMBDA * (w[subset] * violation).mean() + BETA * (1 - w).mean()
    if penalty != "none":
        assert float(out["loss_lipschitz"].detach()) > 0.01  # the Lipschitz term is active
    torch.testing.assert_close(_total(out).detach(), eq3, rtol=1e-6, atol=1e-6 if penalty != "jacobian" else 1e-5)
    torch.testing.assert_close(out["loss_dynamics"].detach(), (w * error).mean(), rtol=1e-6, atol=1e-6)
    torch.testing.assert_close(out["loss_slack"].detach(), BETA * (1 - w).mean(), rtol=1e-6, atol=1e-6)
    # the diagnostic mse stays the unweighted per-dimension mean
    torch.testing.assert_close(out["mse"], sq.mean(), rtol=1e-6, atol=1e-6)
    # the per-dimension mean of the earlier implementation is a different number on this batch
    assert abs(float(old) - float(eq3)) > 0.1 * float(eq3), (float(old), float(eq3))


def test_slack_dynamics_term_sums_the_squared_error_over_dimensions():
    """3-d residual: the weighted error term is 3× the weighted per-dimension mean (what the loss used before)."""
    td, model, slack = _hand_made()
    with torch.no_grad():
        _, sq, w = _by_hand(td, model, slack)
        out = _loss(model, slack, "none")(td)
    assert float(out["loss_dynamics"]) == pytest.approx(3 * float((w * sq.mean(-1)).mean()), rel=1e-6)


def test_keep_weights_and_kept_fraction_report_what_the_weights_say():
    td, model, slack = _hand_made(seed=1)
    loss = _loss(model, slack, "none")
    w = loss.keep_weights(td)
    with torch.no_grad():
        _, _, expected = _by_hand(td, model, slack)
    assert w.shape == (N,) and not w.requires_grad and ((w > 0) & (w < 1)).all()
    torch.testing.assert_close(w, expected, rtol=0, atol=0)
    share = float((w > 0.5).float().mean())
    assert 0.05 < share < 0.95
    assert float(loss(td)["kept_fraction"]) == pytest.approx(share, abs=1e-7)
    assert loss.kept_fraction(td) == pytest.approx(share, abs=1e-7)
    # a fresh slack network keeps everything
    fresh = _loss(model, SlackNetwork(3), "none")
    assert fresh.kept_fraction(td) == 1.0
    with pytest.raises(ValueError, match="slack"):
        DynamicsLoss(make_dynamics_module(model)).keep_weights(td)


def _pendulum_disc_slack_cost() -> float:
    from omegaconf import OmegaConf

    return float(OmegaConf.load(REPO_ROOT / "conf" / "task" / "pendulum_disc.yaml").dynamics.continuity.cost)


def test_slack_drops_the_wall_transitions_on_pendulum_disc():
    task = get_task("pendulum_disc")
    env = task.make_env(12, 0)
    demos = collect_demonstrations(env, task.make_expert(), 12, 200, success_fn=task.success_fn,
                                   only_successful=task.successful_demos_only)
    env.close()
    demos = demos.select("observation", "action", ("next", "observation"))
    obs, act, nxt = demos["observation"], demos["action"], demos["next", "observation"]
    # a wall transition: the env's step differs from the same step of the pendulum without the wall
    torch.testing.assert_close(nxt, P.pendulum_step(obs, act, P.DEFAULT_WALL_ANGLE), rtol=0, atol=0)
    wall = (nxt - P.pendulum_step(obs, act)).norm(dim=-1) > 1e-4
    assert int(wall.sum()) >= 20, int(wall.sum())  # 28 of 2400 with these demonstrations

    beta = _pendulum_disc_slack_cost()
    torch.manual_seed(0)
    model = ResidualDynamics(3, 1, hidden=(64, 64)).fit_normalization(demos)
    penalty = SamplingPenalty(lipschitz=2.0, weight=1e-3, sigma=3e-4, num_samples=1)
    loss = DynamicsLoss(make_dynamics_module(model), continuity=Slack(cost=beta, penalty=penalty), network=SlackNetwork(3))
    opt = torch.optim.Adam(loss.parameters(), lr=3e-3)
    for _ in range(1000):
        out = loss(demos)
        opt.zero_grad()
        _total(out).backward()
        opt.step()

    w = loss.keep_weights(demos)
    wall_dropped = float((w[wall] < 0.5).float().mean())
    other_kept = float((w[~wall] > 0.5).float().mean())
    assert wall_dropped >= 0.8, wall_dropped  # observed: 1.0
    assert other_kept >= 0.95, other_kept  # observed: 0.977
    # the slack is a function of the state only: the few other transitions it drops are next to the wall
    offset = torch.remainder(P.angle(obs) - P.DEFAULT_WALL_ANGLE + math.pi, 2 * math.pi) - math.pi
    assert (offset[(~wall) & (w < 0.5)].abs() < 0.3).all()
