"""BC policies fit their own training set: output range from its actions (box as the final clamp), input
standardisation from its observations, and epochs over it (the release's rule) unless told otherwise."""
from __future__ import annotations

import warnings

import pytest
import torch
from tensordict import TensorDict
from torchrl.objectives import BCLoss

from ccil_rl.data.buffers import make_buffer
from ccil_rl.modules.policy import make_bc_policy
from ccil_rl.methods import METHODS, training_set
from ccil_rl.run.stages import policy_steps, prepare_demonstrations, train_policy
from ccil_rl.tasks import get_task
from ccil_rl.training import make_offline_trainer
from test_cli import compose_cfg

LOW, HIGH = -torch.ones(2), torch.ones(2)


def _sliver_data(n: int, seed: int) -> TensorDict:
    """Actions that occupy 1% of the box [-1, 1]²: 0.3 + 0.01·tanh(linear map of the observation)."""
    g = torch.Generator().manual_seed(seed)
    obs = torch.randn(n, 4, generator=g)
    w = torch.tensor([[0.9, -0.4, 0.2, 0.0], [0.1, 0.5, -0.7, 0.3]])
    return TensorDict({"observation": obs, "action": 0.3 + 0.01 * torch.tanh(obs @ w.T)}, batch_size=[n])


def _r2(policy, data) -> float:
    with torch.no_grad():
        pred = policy.module(data["observation"])
    target = data["action"]
    return float(1 - (pred - target).pow(2).sum() / (target - target.mean(0)).pow(2).sum())


def _fit(data: TensorDict, **kwargs) -> torch.nn.Module:
    torch.manual_seed(0)
    policy = make_bc_policy(4, 2, LOW, HIGH, hidden=(64, 64), observations=data["observation"], **kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        loss = BCLoss(policy, loss_function="mse")
    make_offline_trainer(loss, make_buffer(data), optim_steps=800, batch_size=128, lr=1e-3, progress_bar=False).train()
    return policy


def test_bc_fits_actions_that_occupy_one_percent_of_the_box_when_scaled_from_the_data():
    train, test = _sliver_data(2048, 0), _sliver_data(512, 1)
    assert _r2(_fit(train, actions=train["action"]), test) >= 0.95
    assert _r2(_fit(train), test) < 0.9  # scaled from the box, the same training does not resolve them


def test_policy_output_spans_the_training_actions_and_the_box_clamps_it():
    actions = torch.tensor([[-0.2, 0.5], [0.2, 0.7]])
    policy = make_bc_policy(4, 2, LOW, HIGH, hidden=(8,), tanh_output=True,
                            observations=torch.randn(16, 4), actions=actions)
    with torch.no_grad():
        for p in policy.parameters():
            p.mul_(100)
        out = policy.module(100 * torch.randn(2000, 4))
    assert (out[:, 0] >= -0.2 - 1e-6).all() and (out[:, 0] <= 0.2 + 1e-6).all()
    assert (out[:, 1] >= 0.5 - 1e-6).all() and (out[:, 1] <= 0.7 + 1e-6).all()
    linear = make_bc_policy(4, 2, LOW, HIGH, hidden=(8,), observations=torch.randn(16, 4), actions=actions)
    with torch.no_grad():
        for p in linear.parameters():
            p.mul_(100)
        assert (linear.module(100 * torch.randn(2000, 4)).abs() <= 1.0).all()  # the box clamps a linear output


def test_a_constant_action_dimension_gets_a_floored_range_not_a_division_by_zero():
    actions = torch.tensor([[0.4, -0.1], [0.4, 0.3]])
    policy = make_bc_policy(4, 2, LOW, HIGH, tanh_output=True, observations=torch.randn(8, 4), actions=actions)
    out = policy.module(torch.randn(10, 4))
    assert torch.isfinite(out).all()
    torch.testing.assert_close(out[:, 0], torch.full((10,), 0.4), atol=1e-5, rtol=0)


def test_weighted_input_standardisation_fits_the_mixture_the_buffer_samples():
    expert, labels = torch.zeros(100, 1), torch.ones(10, 1)
    weights = torch.cat((torch.full((100,), 0.5 / 100), torch.full((10,), 0.5 / 10)))
    norm = make_bc_policy(1, 1, -torch.ones(1), torch.ones(1), observations=torch.cat((expert, labels)),
                          weights=weights).module.obs_norm
    torch.testing.assert_close(norm.loc, torch.tensor([0.5]))
    torch.testing.assert_close(norm.scale, torch.tensor([0.5]))


# ------------------------------------------------------------------------------------------ pipeline
@pytest.fixture(scope="module")
def pendulum_setup(cont_demos):
    cfg = compose_cfg("budget=smoke", "progress=false", "logger.backend=none")
    labels = cont_demos.select("observation", "action").clone()
    labels["observation"] = labels["observation"] + 0.5
    labels["action"] = labels["action"] * 0.0 + 2.5
    labels["accepted"] = torch.arange(labels.shape[0]) % 2 == 0
    return cfg, get_task("pendulum_cont"), cont_demos, labels


def test_ccil_policy_standardises_and_scales_on_expert_plus_accepted_labels(pendulum_setup):
    cfg, task, demos, labels = pendulum_setup
    policy, _ = train_policy("ccil", demos, labels, cfg, task, seed=0, progress=False)
    rows = torch.cat((demos["observation"], labels["observation"][labels["accepted"]]))
    net = policy.module
    torch.testing.assert_close(net.obs_norm.loc, rows.mean(0))
    top = torch.cat((demos["action"], labels["action"][labels["accepted"]])).max(0).values
    torch.testing.assert_close(net.action_norm.loc + net.action_norm.scale, top)
    bc, _ = train_policy("bc", demos, labels, cfg, task, seed=0, progress=False)
    torch.testing.assert_close(bc.module.obs_norm.loc, demos["observation"].mean(0))


def test_a_ccil_policy_standardised_on_the_expert_data_keeps_a_dimension_the_expert_holds_constant_unmagnified(
        pendulum_setup):
    """Labels that move a dimension the demonstrations never vary give it a tiny spread; standardised on the
    training set, the policy divides evaluation noise there by that spread; on the expert data, it stays at scale 1
    (a constant dimension's) and the standardisation is BC's."""
    cfg, task, demos, labels = pendulum_setup
    demos, labels = demos.clone(), labels.clone()
    demos["observation"][:, -1] = 0.5  # held constant by the expert
    labels["observation"][:, -1] = 0.5 + 1e-4 * torch.randn(labels.shape[0], generator=torch.Generator().manual_seed(0))
    own, _ = train_policy("ccil", demos, labels, cfg, task, seed=0, progress=False)
    assert own.module.obs_norm.scale[-1] < 1e-3
    cfg = cfg.copy()
    cfg.policy.obs_scaler_on = "expert_data"
    expert, _ = train_policy("ccil", demos, labels, cfg, task, seed=0, progress=False)
    bc, _ = train_policy("bc", demos, labels, cfg, task, seed=0, progress=False)
    assert expert.module.obs_norm.scale[-1] == 1.0
    torch.testing.assert_close(expert.module.obs_norm.scale, bc.module.obs_norm.scale)
    torch.testing.assert_close(expert.module.obs_norm.loc, bc.module.obs_norm.loc)
    top = torch.cat((demos["action"], labels["action"][labels["accepted"]])).max(0).values
    torch.testing.assert_close(expert.module.action_norm.loc + expert.module.action_norm.scale, top)  # still its own


def test_ccil_trains_epochs_over_its_own_training_set_and_equal_steps_is_an_option(pendulum_setup):
    cfg, task, demos, labels = pendulum_setup
    n_expert, n_labels = demos.shape[0], int(labels["accepted"].sum())
    _, _, union = training_set(METHODS["ccil"], demos, labels, None)
    _, weights, balanced = training_set(METHODS["ccil"], demos, labels, 0.5)
    assert union == n_expert + n_labels and balanced == 2 * n_expert
    torch.testing.assert_close(weights.sum(), torch.tensor(1.0))
    pcfg = cfg.policy.copy()
    pcfg.epochs, pcfg.batch_size = 10, 32
    assert policy_steps(pcfg, n_expert, union, None) == -(-10 * (n_expert + n_labels) // 32)
    pcfg.epochs_over = "expert_data"
    assert policy_steps(pcfg, n_expert, union, None) == -(-10 * n_expert // 32)
    assert policy_steps(pcfg, n_expert, union, 3) == 3  # the budget's cap


def test_release_policy_class_is_the_default_and_recorded():
    cfg = compose_cfg()
    assert (cfg.policy.name, list(cfg.policy.hidden), cfg.policy.tanh_output) == ("release", [256, 256], True)
    assert compose_cfg("policy=mlp64").policy.name == "mlp64"


def test_bc_at_the_paper_budget_fits_drone_hover_demonstrations():
    """The drone experts' actions span ~2% of the box: BC at the release's 20 epochs must still fit them
    (R² ≥ 0.95 on a random tenth of the steps held back; scaled from the box it was below zero)."""
    # the release's 5 demonstrations at its own execution noise, whatever the task's selection chose
    cfg = compose_cfg("task=drone_hover", "budget=paper", "task.demos=5", "task.actuation_noise_rpm=null",
                      "progress=false", "logger.backend=none")
    task = get_task("drone_hover")
    demos = prepare_demonstrations(cfg, task)
    held = torch.randperm(demos.shape[0], generator=torch.Generator().manual_seed(0)) < demos.shape[0] // 10
    policy, _ = train_policy("bc", demos[~held], None, cfg, task, seed=0, progress=False)
    assert _r2(policy, demos[held]) >= 0.95
