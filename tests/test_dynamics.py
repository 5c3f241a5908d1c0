"""ResidualDynamics, DynamicsLoss with every continuity option, and the Lipschitz tools."""
from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch.func import jacrev, vmap

from ccil_rl.modules.dynamics import PREDICTION_KEY, ResidualDynamics, make_dynamics_module
from ccil_rl.modules.lipschitz import (
    SpectralProjection,
    jacobian_spectral_norm,
    linear_layers,
    linearize_mlp,
    network_lipschitz_bound,
    power_iteration_norm,
)
from ccil_rl.modules.slack import SlackNetwork
from ccil_rl.objectives.continuity import (
    CONTINUITY,
    JacobianPenalty,
    NoContinuity,
    SamplingPenalty,
    Slack,
    SpectralCap,
)
from ccil_rl.objectives.dynamics import DynamicsLoss

from conftest import make_transitions

OPTIONS = [
    ("none", None),
    ("spectral", None),
    ("sampling", None),
    ("jacobian", None),
    ("slack", "sampling"),
    ("slack", "jacobian"),
]
OPTION_IDS = ["none", "spectral", "sampling", "jacobian", "slack-sampling", "slack-jacobian"]
# the settings DynamicsLoss used by default before options were objects (5 perturbations per point)
PENALTIES = {"sampling": lambda **kw: SamplingPenalty(num_samples=5, **kw), "jacobian": JacobianPenalty}


def _option(continuity, slack_penalty=None, **kwargs):
    if continuity == "slack":
        return Slack(penalty=PENALTIES[slack_penalty](**kwargs))
    if continuity in PENALTIES:
        return PENALTIES[continuity](**kwargs)
    return {"none": NoContinuity, "spectral": SpectralCap}[continuity](**kwargs)


def _loss(model, continuity, slack_penalty=None, **kwargs):
    loss = DynamicsLoss(make_dynamics_module(model), continuity=_option(continuity, slack_penalty, **kwargs))
    return loss, loss.continuity_network


def _total(out):
    return sum(v for k, v in out.items() if k.startswith("loss_"))


def _exact_jacobian_norm(fn, x):
    jac = vmap(jacrev(fn))(x)
    return torch.linalg.matrix_norm(jac, ord=2)


# --------------------------------------------------------------------------------- ResidualDynamics
def test_residual_dynamics_predicts_in_raw_units():
    td = make_transitions(256, seed=0)
    torch.manual_seed(0)
    model = ResidualDynamics(3, 1, hidden=(16, 16))
    # stats kept inside the module, as buffers of its state dict
    assert {"obs_norm.loc", "obs_norm.scale", "action_norm.loc", "residual_norm.scale"} <= set(model.state_dict())
    model.fit_normalization(td)
    obs, act = td["observation"], td["action"]
    torch.testing.assert_close(model.obs_norm.loc, obs.mean(0))
    torch.testing.assert_close(model.residual_norm.scale, (td["next", "observation"] - obs).std(0))
    x = torch.cat(((obs - obs.mean(0)) / obs.std(0), (act - act.mean(0)) / act.std(0)), -1)
    expected = obs + model.net(x) * model.residual_norm.scale + model.residual_norm.loc
    torch.testing.assert_close(model(obs, act), expected)
    torch.testing.assert_close(model.residual(obs, act), expected - obs)
    # a model loaded from the state dict predicts the same (the normalisation travels with it)
    clone = ResidualDynamics(3, 1, hidden=(16, 16))
    clone.load_state_dict(model.state_dict())
    torch.testing.assert_close(clone(obs, act), model(obs, act))


def test_residual_dynamics_learns_data_with_large_offsets_and_scales():
    g = torch.Generator().manual_seed(0)
    n = 1024
    loc = torch.tensor([1000.0, -500.0, 3.0])
    scale = torch.tensor([200.0, 0.01, 1.0])
    z, u = torch.randn(n, 3, generator=g), torch.randn(n, 1, generator=g)
    A, b = 0.3 * torch.randn(3, 3, generator=g), 0.3 * torch.randn(3, 1, generator=g)
    obs = loc + scale * z
    act = 50.0 + 10.0 * u
    residual = scale * 0.05 * (z @ A.T + u @ b.T) + torch.tensor([5.0, 0.0, -1.0])
    td = TensorDict({"observation": obs, "action": act, "next": {"observation": obs + residual}}, [n])
    torch.manual_seed(0)
    model = ResidualDynamics(3, 1, hidden=(64, 64)).fit_normalization(td)
    loss = DynamicsLoss(make_dynamics_module(model))
    opt = torch.optim.Adam(loss.parameters(), lr=3e-3)
    for _ in range(300):
        batch = td[torch.randint(0, n, (128,))]
        out = loss(batch)
        opt.zero_grad()
        out["loss_dynamics"].backward()
        opt.step()
    with torch.no_grad():
        err = model.residual(obs, act) - residual
    rel = err.abs().mean(0) / residual.std(0)
    assert (rel < 0.1).all(), rel  # every dimension, the 0.01-scale one included
    with torch.no_grad():
        pred = model(obs, act)
    assert ((pred - (obs + residual)).abs().mean(0) < 0.1 * residual.std(0)).all()


def test_make_dynamics_module_writes_prediction_key():
    td = make_transitions(32)
    model = ResidualDynamics(3, 1, hidden=(8,)).fit_normalization(td)
    module = make_dynamics_module(model)
    assert isinstance(module, TensorDictModule)
    assert PREDICTION_KEY == ("next", "observation_pred")
    assert list(module.in_keys) == ["observation", "action"] and list(module.out_keys) == [PREDICTION_KEY]
    out = module(td.clone())
    torch.testing.assert_close(out["next", "observation_pred"], model(td["observation"], td["action"]))
    torch.testing.assert_close(out["next", "observation"], td["next", "observation"])  # left alone


def test_state_jacobian_norm_is_in_raw_units():
    td = make_transitions(64, scale=5.0)
    torch.manual_seed(0)
    model = ResidualDynamics(3, 1, hidden=(16, 16), activation="tanh").fit_normalization(td)
    obs, act = td["observation"][:16], td["action"][:16]
    est = model.state_jacobian_norm(obs, act, iterations=60)
    exact = torch.stack([
        torch.linalg.matrix_norm(torch.func.jacrev(lambda s: model.residual(s[None], a[None])[0])(s), ord=2)
        for s, a in zip(obs, act)
    ])
    torch.testing.assert_close(est, exact, rtol=1e-3, atol=1e-6)


def test_the_input_floor_bounds_the_raw_jacobian_of_a_barely_varying_state_dimension():
    td = make_transitions(64, scale=1.0)
    td["observation"][:, 2] = 1e-5 * torch.tensor([1.0, -1.0]).repeat(32)  # varies, but hardly (std ≈ 1e-5)
    models = {}
    for eps in (0.0, 1e-3):
        torch.manual_seed(0)  # the same network: only the scaler differs
        models[eps] = ResidualDynamics(3, 1, hidden=(16, 16), obs_std_eps=eps).fit_normalization(td)
    std = td["observation"].std(0)
    torch.testing.assert_close(models[0.0].obs_norm.scale, std)
    torch.testing.assert_close(models[1e-3].obs_norm.scale, std + 1e-3)
    torch.testing.assert_close(models[1e-3].residual_norm.scale, models[0.0].residual_norm.scale)  # outputs as before
    column = {eps: models[eps].state_jacobian(td["observation"], td["action"])[..., 2].norm(dim=-1).median()
              for eps in models}
    assert float(column[0.0]) > 50 * float(column[1e-3]) > 0  # ∝ 1/σ: ~1e5 against ~1e2


# -------------------------------------------------------------------------------------- DynamicsLoss
@pytest.mark.parametrize("continuity,slack_penalty", OPTIONS, ids=OPTION_IDS)
def test_dynamics_loss_outputs_and_gradients(continuity, slack_penalty):
    td = make_transitions(256)
    torch.manual_seed(0)
    model = ResidualDynamics(3, 1, hidden=(32, 32)).fit_normalization(td)
    loss, slack = _loss(model, continuity, slack_penalty)
    out = loss(td)
    loss_keys = {k for k in out.keys() if k.startswith("loss_")}
    expected = {"loss_dynamics"}
    if continuity in ("sampling", "jacobian", "slack"):
        expected.add("loss_lipschitz")
    if continuity == "slack":
        expected.add("loss_slack")
        assert 0.0 <= float(out["kept_fraction"]) <= 1.0
    assert loss_keys == expected
    for key in loss_keys | {"mse"}:
        assert out[key].ndim == 0 and torch.isfinite(out[key]), key
    assert not out["mse"].requires_grad
    # every parameter the optimiser will see gets a gradient, the slack network's included
    params = list(model.net.parameters()) + (list(slack.parameters()) if slack is not None else [])
    loss_params = set(map(id, loss.parameters()))
    assert all(id(p) in loss_params for p in params)
    _total(out).backward()
    for p in params:
        assert p.grad is not None and torch.isfinite(p.grad).all() and p.grad.abs().sum() > 0


@pytest.mark.parametrize("continuity,slack_penalty", OPTIONS, ids=OPTION_IDS)
def test_dynamics_loss_training_reduces_mse(continuity, slack_penalty):
    td = make_transitions(512, seed=1)
    torch.manual_seed(0)
    model = ResidualDynamics(3, 1, hidden=(32, 32)).fit_normalization(td)
    loss, _ = _loss(model, continuity, slack_penalty)
    projection = loss.continuity.projection(model)  # the spectral option's, None for the others
    opt = torch.optim.Adam(loss.parameters(), lr=3e-3)
    with torch.no_grad():
        before = float(loss(td)["mse"])
    for _ in range(200):
        out = loss(td[torch.randint(0, 512, (128,))])
        opt.zero_grad()
        _total(out).backward()
        opt.step()
        if projection is not None:
            projection()
    with torch.no_grad():
        after = float(loss(td)["mse"])
    assert after < 0.1 * before, (before, after)


@pytest.mark.parametrize("penalty", ["sampling", "jacobian"])
def test_lipschitz_penalty_zero_within_L_and_positive_for_tiny_L(penalty):
    td = make_transitions(128)
    torch.manual_seed(0)
    model = ResidualDynamics(3, 1, hidden=(16, 16)).fit_normalization(td)
    with torch.no_grad():
        for layer in linear_layers(model.net):
            layer.weight.mul_(0.2)
    assert model.network_lipschitz_bound() < 0.5  # globally far below L = 2
    within = _loss(model, penalty, lipschitz=2.0, weight=1.0)[0](td).detach()
    assert float(within["loss_lipschitz"]) == 0.0 and float(within["lipschitz_violation"]) == 0.0
    tiny = _loss(model, penalty, lipschitz=1e-6, weight=1.0)[0](td).detach()
    assert float(tiny["loss_lipschitz"]) > 0.0
    # the violation is about the local Jacobian norm, which is positive and below the global bound
    assert 0.0 < float(tiny["lipschitz_violation"]) <= model.network_lipschitz_bound() + 1e-6
    # and the same with the slack weighting
    slack_loss, _ = _loss(model, "slack", penalty, lipschitz=1e-6, weight=1.0)
    assert float(slack_loss(td)["loss_lipschitz"].detach()) > 0.0


def test_dynamics_loss_rejects_bad_options():
    from ccil_rl.errors import ConfigError

    model = ResidualDynamics(3, 1, hidden=(8,))
    with pytest.raises(TypeError, match="continuity"):
        DynamicsLoss(make_dynamics_module(model), continuity="smooth")
    with pytest.raises(ConfigError, match=r"^dynamics\.continuity\.penalty\.name: expected a per-sample Lipschitz penalty"):
        DynamicsLoss(make_dynamics_module(model), continuity=Slack(penalty=SpectralCap()))
    with pytest.raises(ConfigError, match=r"^dynamics\.continuity\.fraction: expected a value in \(0, 1\], got 1\.5$"):
        DynamicsLoss(make_dynamics_module(model), continuity=SamplingPenalty(fraction=1.5))
    with pytest.raises(ValueError, match="trains no network"):
        DynamicsLoss(make_dynamics_module(model), continuity=SpectralCap(), network=SlackNetwork(3))
    assert set(CONTINUITY) == {"none", "spectral", "sampling", "jacobian", "slack"}


def test_the_slack_option_makes_its_network_unless_given_one():
    model = ResidualDynamics(3, 1, hidden=(8,))
    made = DynamicsLoss(make_dynamics_module(model), continuity=Slack())
    assert isinstance(made.continuity_network, SlackNetwork)
    given = SlackNetwork(3, hidden=(4,))
    assert DynamicsLoss(make_dynamics_module(model), continuity=Slack(), network=given).continuity_network is given
    assert DynamicsLoss(make_dynamics_module(model), continuity=SamplingPenalty()).continuity_network is None


def test_slack_weights_start_by_keeping_everything():
    slack = SlackNetwork(3)
    w = slack(torch.randn(100, 3))
    assert w.shape == (100,) and ((w > 0.5) & (w < 1)).all()


# ------------------------------------------------------------------------------------ Lipschitz tools
def _big_mlp(seed=0):
    torch.manual_seed(seed)
    model = ResidualDynamics(4, 2, hidden=(32, 16))
    with torch.no_grad():
        for layer in linear_layers(model.net):
            layer.weight.mul_(10.0)
    return model.net


def test_spectral_projection_exact_caps_every_layer():
    net = _big_mlp()
    cap = 1.5
    SpectralProjection(net, cap).exact()
    norms = [float(torch.linalg.matrix_norm(l.weight.detach(), ord=2)) for l in linear_layers(net)]
    assert len(norms) == 3 and all(n <= cap * (1 + 1e-5) for n in norms)
    assert network_lipschitz_bound(net) <= cap ** len(norms) * (1 + 1e-5)


def test_spectral_projection_power_iteration_converges_to_the_cap():
    net = _big_mlp(1)
    cap = 2.0
    projection = SpectralProjection(net, cap)
    for _ in range(30):
        projection()
    norms = [float(torch.linalg.matrix_norm(l.weight.detach(), ord=2)) for l in linear_layers(net)]
    assert all(n <= cap * (1 + 1e-3) for n in norms), norms
    assert all(n >= cap * (1 - 1e-3) for n in norms)  # they were all above: projected onto the cap, not below
    assert network_lipschitz_bound(net) <= cap**3 * (1 + 3e-3)


def test_spectral_projection_during_training_keeps_norms_near_the_cap():
    td = make_transitions(256)
    torch.manual_seed(0)
    model = ResidualDynamics(3, 1, hidden=(32, 32)).fit_normalization(td)
    cap = 0.8  # below what the data ask for, so the projection is active
    loss = DynamicsLoss(make_dynamics_module(model), continuity=SpectralCap(cap))
    projection = loss.continuity.projection(model)
    assert isinstance(projection, SpectralProjection) and projection.cap == cap
    opt = torch.optim.Adam(loss.parameters(), lr=1e-2)
    for _ in range(100):
        out = loss(td)
        opt.zero_grad()
        out["loss_dynamics"].backward()
        opt.step()
        projection()
    norms = [float(torch.linalg.matrix_norm(l.weight.detach(), ord=2)) for l in linear_layers(model.net)]
    assert all(n <= cap * 1.05 for n in norms), norms
    projection.exact()
    assert model.network_lipschitz_bound() <= cap**3 * (1 + 1e-5)


def test_spectral_projection_leaves_small_layers_alone():
    net = _big_mlp()
    with torch.no_grad():
        for layer in linear_layers(net):
            layer.weight.mul_(1e-3)
    before = [l.weight.clone() for l in linear_layers(net)]
    projection = SpectralProjection(net, 2.0)
    projection()
    projection.exact()
    for w, l in zip(before, linear_layers(net)):
        assert torch.equal(w, l.weight)


def test_network_lipschitz_bound_is_the_product_of_layer_norms():
    net = _big_mlp()
    expected = 1.0
    for layer in linear_layers(net):
        expected *= float(torch.linalg.svdvals(layer.weight.detach().double())[0])
    assert network_lipschitz_bound(net) == pytest.approx(expected, rel=1e-5)


@pytest.mark.parametrize("activation", ["tanh", "relu"])
def test_jacobian_spectral_norm_matches_exact(activation):
    torch.manual_seed(0)
    mlp = ResidualDynamics(4, 1, hidden=(16, 16), activation=activation).net.double()
    x = torch.randn(32, 5, dtype=torch.float64)
    exact = _exact_jacobian_norm(mlp, x)
    est = jacobian_spectral_norm(mlp, x, iterations=200, generator=torch.Generator().manual_seed(0))
    assert est.shape == (32,)
    torch.testing.assert_close(est, exact, rtol=1e-3, atol=0)
    # few iterations underestimate (a power iteration never overshoots the top singular value)
    rough = jacobian_spectral_norm(mlp, x, iterations=1, generator=torch.Generator().manual_seed(0))
    assert (rough <= exact * (1 + 1e-9)).all()


def test_jacobian_spectral_norm_differentiable():
    torch.manual_seed(0)
    mlp = ResidualDynamics(3, 1, hidden=(8,), activation="tanh").net
    x = torch.randn(10, 4)
    est = jacobian_spectral_norm(mlp, x, iterations=5, differentiable=True)
    assert est.requires_grad
    est.sum().backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in mlp.parameters() if p.ndim == 2)
    assert not jacobian_spectral_norm(mlp, x, iterations=5).requires_grad


@pytest.mark.parametrize("activation", ["tanh", "relu", "elu"])
def test_linearized_mlp_products_match_autograd(activation):
    torch.manual_seed(0)
    mlp = ResidualDynamics(4, 2, hidden=(16, 16), activation=activation).net.double()
    x, v, u = torch.randn(12, 6, dtype=torch.float64), torch.randn(12, 6, dtype=torch.float64), torch.randn(12, 4, dtype=torch.float64)
    out, (jvp_fn, vjp_fn) = linearize_mlp(mlp, x)
    jac = vmap(jacrev(mlp))(x)  # [12, 4, 6]
    torch.testing.assert_close(out, mlp(x))
    torch.testing.assert_close(jvp_fn(v), torch.einsum("noi,ni->no", jac, v))
    torch.testing.assert_close(vjp_fn(u), torch.einsum("noi,no->ni", jac, u))
    exact = _exact_jacobian_norm(mlp, x)
    est = power_iteration_norm((jvp_fn, vjp_fn), torch.randn(12, 6, dtype=torch.float64), iterations=200)
    torch.testing.assert_close(est, exact, rtol=1e-3, atol=0)


def test_linearize_mlp_refuses_layers_it_cannot_differentiate():
    with pytest.raises(TypeError, match="unsupported layer Softplus"):
        linearize_mlp(torch.nn.Sequential(torch.nn.Linear(3, 3), torch.nn.Softplus()), torch.randn(2, 3))


@pytest.mark.parametrize("wrt", ["joint", "state"])
def test_model_linearization_is_the_jacobian_of_the_raw_residual(wrt):
    torch.manual_seed(0)
    data = TensorDict({"observation": 3 * torch.randn(64, 4) + 1, "action": 0.2 * torch.randn(64, 2),
                       "next": {"observation": torch.randn(64, 4)}}, [64])
    model = ResidualDynamics(4, 2, hidden=(16,), activation="tanh").fit_normalization(data).double()
    obs, act = data["observation"][:8].double(), data["action"][:8].double()
    residual, (jvp_fn, vjp_fn) = model.linearize(obs, act, wrt=wrt)
    torch.testing.assert_close(residual, model.residual(obs, act))
    if wrt == "joint":
        jac = vmap(jacrev(lambda x: model.residual(x[:4], x[4:])))(torch.cat((obs, act), -1))
    else:
        jac = vmap(jacrev(lambda s, a: model.residual(s, a)))(obs, act)
    v, u = torch.randn(8, jac.shape[-1], dtype=torch.float64), torch.randn(8, 4, dtype=torch.float64)
    torch.testing.assert_close(jvp_fn(v), torch.einsum("noi,ni->no", jac, v))
    torch.testing.assert_close(vjp_fn(u), torch.einsum("noi,no->ni", jac, u))


def test_the_jacobian_penalty_differentiates_through_the_linearization():
    torch.manual_seed(0)
    mlp = ResidualDynamics(3, 1, hidden=(8,), activation="relu").net
    _, products = linearize_mlp(mlp, torch.randn(10, 4))
    est = power_iteration_norm(products, torch.randn(10, 4), iterations=3, differentiable=True)
    est.sum().backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in mlp.parameters() if p.ndim == 2)
