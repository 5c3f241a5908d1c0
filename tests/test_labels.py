"""CorrectiveLabeler: closed-form roots on a linear system, known-dynamics labels, outputs and rejection."""
from __future__ import annotations

import pytest
import torch

from ccil_rl.data.demos import collect_demonstrations
from ccil_rl.labels.labeler import CorrectiveLabeler, oracle_label_error, residual_from_next_state
from ccil_rl.labels.solvers import solve_broyden, solve_fixed_point, solve_newton, state_jacobian
from ccil_rl.modules.dynamics import ResidualDynamics
from ccil_rl.tasks import get_task

OUT_KEYS = ("observation", "action", "label_error", "distance", "accepted", "converged", "target_observation", "source_index")


def _backtrack_root(A, B, s, a):
    """``(I + A) s^G + B a = s*``."""
    eye = torch.eye(A.shape[0], dtype=torch.float64)
    return torch.linalg.solve(eye + A.double(), (s.double() - a.double() @ B.double().T).T).T


# ----------------------------------------------------------------------------------- linear system
@pytest.mark.parametrize("solver", ["fixed_point", "newton", "broyden"])
def test_backtrack_root_on_a_linear_system(linear_system, solver):
    A, B, f, td = linear_system
    labels = CorrectiveLabeler(f, mode="backtrack", solver=solver, tolerance=1e-6, max_iterations=100)(td)
    assert labels["converged"].all() and labels["accepted"].all()
    expected = _backtrack_root(A, B, td["observation"], td["action"])
    torch.testing.assert_close(labels["observation"].double(), expected, atol=1e-5, rtol=0)
    assert torch.equal(labels["action"], td["action"])  # BackTrack keeps the expert action
    assert torch.equal(labels["target_observation"], td["observation"])
    # the label really leads onto the expert state
    torch.testing.assert_close(labels["observation"] + f(labels["observation"], labels["action"]), td["observation"], atol=1e-5, rtol=0)


@pytest.mark.parametrize("solver", ["fixed_point", "newton", "broyden"])
def test_disturbed_action_root_on_a_linear_system(linear_system, solver):
    A, B, f, td = linear_system
    draws, delta = 4, 0.1
    labels = CorrectiveLabeler(
        f, mode="disturbed_action", solver=solver, num_draws=draws, action_noise=delta, tolerance=1e-6, max_iterations=100
    )(td)
    n = td.shape[0]
    assert labels.shape[0] == n * draws and labels["converged"].all()
    anchor_action = td["action"].repeat_interleave(draws, 0)
    target = td["next", "observation"].repeat_interleave(draws, 0)
    noise = labels["action"] - anchor_action
    assert abs(float(noise.std()) - delta) < 0.1 * delta and abs(float(noise.mean())) < 0.1 * delta
    # s^G = (I + A)^{-1}(s*_{t+1} − B (a* + Δ))
    expected = _backtrack_root(A, B, target, labels["action"])
    torch.testing.assert_close(labels["observation"].double(), expected, atol=1e-5, rtol=0)
    assert torch.equal(labels["target_observation"], target)


@pytest.mark.parametrize("init", ["target", "expert_state"])
@pytest.mark.parametrize("mode", ["backtrack", "disturbed_action"])
def test_explicit_is_one_fixed_point_step_from_the_named_start(linear_system, mode, init):
    A, B, f, td = linear_system
    draws = 3 if mode == "disturbed_action" else 1
    labels = CorrectiveLabeler(f, mode=mode, solver="explicit", init=init, num_draws=draws, action_noise=0.05)(td)
    obs = td["observation"].repeat_interleave(draws, 0)
    target = td["observation"] if mode == "backtrack" else td["next", "observation"].repeat_interleave(draws, 0)
    start = target if init == "target" else obs
    # target: s^G = target − f(target, a) (for DisturbedAction the release's next_s − f(next_s, a + Δ));
    # expert_state: s^G = target − f(s*_t, a)
    torch.testing.assert_close(labels["observation"], target - f(start, labels["action"]))
    assert labels["converged"].all()  # explicit labels are always "converged" when finite
    one_step = solve_fixed_point(f, start, labels["action"], target, tolerance=0.0, max_iterations=1)[0]
    torch.testing.assert_close(labels["observation"], one_step)


def test_explicit_disturbed_action_from_the_expert_state_carries_no_correction_with_a_tiny_delta(linear_system):
    """With δ = 1e-5 and the true dynamics, ``s*_{t+1} − f(s*_t, a*_t + Δ)`` is ``s*_t`` to within ``‖B‖·δ``: a copy
    of the expert point. Started from the target, the label moves off it by ``f(s*_t) − f(s*_{t+1})``."""
    A, B, f, td = linear_system
    make = lambda init: CorrectiveLabeler(f, mode="disturbed_action", solver="explicit", init=init, num_draws=2,
                                          action_noise=1e-5)(td)
    obs = td["observation"].repeat_interleave(2, 0)
    at_expert = (make("expert_state")["observation"] - obs).norm(dim=-1)
    at_target = (make("target")["observation"] - obs).norm(dim=-1)
    assert float(at_expert.max()) < 1e-4
    assert float(at_target.median()) > 100 * float(at_expert.max())


def test_labels_start_from_the_target_by_default(linear_system):
    A, B, f, td = linear_system
    default = CorrectiveLabeler(f, mode="disturbed_action", num_draws=2, action_noise=0.05, seed=3)(td)
    named = CorrectiveLabeler(f, mode="disturbed_action", init="target", num_draws=2, action_noise=0.05, seed=3)(td)
    assert torch.equal(default["observation"], named["observation"])


def test_solvers_directly(linear_system):
    A, B, f, td = linear_system
    s, a = td["observation"], td["action"]
    expected = _backtrack_root(A, B, s, a).float()
    for solve in (solve_fixed_point, solve_newton):
        root, converged, residual = solve(f, s.clone(), a, s, tolerance=1e-6, max_iterations=100)
        assert converged.all() and (residual <= 1e-6).all()
        torch.testing.assert_close(root, expected, atol=1e-5, rtol=0)
    # Newton on a linear map converges in one step
    root, converged, _ = solve_newton(f, s.clone(), a, s, tolerance=1e-5, max_iterations=1)
    assert converged.all()
    # the per-sample Jacobian is A everywhere
    jac = state_jacobian(f, s[:5], a[:5])
    torch.testing.assert_close(jac, A.expand(5, -1, -1))


def test_labeler_accepts_a_residual_dynamics_model(linear_system):
    _, _, _, td = linear_system
    torch.manual_seed(0)
    model = ResidualDynamics(3, 2, hidden=(16,)).fit_normalization(td)
    labeler = CorrectiveLabeler(model, mode="backtrack", solver="explicit")
    labels = labeler(td)
    with torch.no_grad():
        expected = td["observation"] - model.residual(td["observation"], td["action"])
    torch.testing.assert_close(labels["observation"], expected)


@pytest.mark.parametrize("activation", ["relu", "tanh"])
def test_the_models_own_state_jacobian_is_the_one_torch_func_gives(linear_system, activation):
    _, _, _, td = linear_system
    torch.manual_seed(1)
    model = ResidualDynamics(3, 2, hidden=(32, 32), activation=activation).fit_normalization(td)
    g = torch.Generator().manual_seed(2)
    s, a = 2 * torch.randn(300, 3, generator=g), torch.randn(300, 2, generator=g)
    ours = model.state_jacobian(s, a, chunk=128)  # three chunks
    assert ours.shape == (300, 3, 3)
    torch.testing.assert_close(ours, state_jacobian(model.residual, s, a), rtol=1e-5, atol=1e-6)


def test_newton_labels_on_a_model_are_the_roots_the_torch_func_jacobian_finds(linear_system):
    """The model's own Jacobian changes only how Newton's steps are computed: the same labels converge, to roots
    within the tolerance, a rounding apart."""
    _, _, _, td = linear_system
    torch.manual_seed(0)
    model = ResidualDynamics(3, 2, hidden=(32, 32), activation="tanh").fit_normalization(td)
    settings = dict(mode="disturbed_action", solver="newton", num_draws=2, action_noise=0.1, tolerance=1e-5)
    ours = CorrectiveLabeler(model, **settings)(td)
    plain = CorrectiveLabeler(lambda s, a: model.residual(s, a), **settings)(td)  # no model: torch.func Jacobian
    assert torch.equal(ours["converged"], plain["converged"]) and ours["converged"].float().mean() > 0.9
    torch.testing.assert_close(ours["observation"], plain["observation"], rtol=0, atol=1e-4)
    root = (ours["observation"] + model.residual(ours["observation"], ours["action"]) - ours["target_observation"])
    assert (root.norm(dim=-1)[ours["converged"]] <= 1e-5).all()


def test_broyden_finds_newtons_roots_near_the_start_from_one_jacobian_a_label(linear_system):
    """Where the root near the start is the only one (labels close to their expert states), Broyden's method changes
    how it is reached, not which: the same labels converge, within the tolerance of Newton's roots, and the
    model's Jacobian is taken once per label instead of at every iterate."""
    _, _, _, td = linear_system
    torch.manual_seed(0)
    model = ResidualDynamics(3, 2, hidden=(32, 32), activation="tanh").fit_normalization(td)
    rows = {"newton": 0, "broyden": 0}

    def counted(solver):
        def jacobian(s, a):
            rows[solver] += s.shape[0]
            return model.state_jacobian(s, a)
        return jacobian

    target, action = td["observation"], td["action"]
    kwargs = dict(tolerance=1e-5, max_iterations=50)
    newton = solve_newton(model.residual, target.clone(), action, target, jacobian=counted("newton"), **kwargs)
    broyden = solve_broyden(model.residual, target.clone(), action, target, jacobian=counted("broyden"), **kwargs)
    assert torch.equal(newton[1], broyden[1]) and newton[1].float().mean() > 0.9
    torch.testing.assert_close(broyden[0][newton[1]], newton[0][newton[1]], rtol=0, atol=1e-4)
    assert (broyden[2][broyden[1]] <= 1e-5).all()
    assert rows["broyden"] <= td.shape[0] < rows["newton"]


def test_broyden_ends_a_row_with_a_singular_jacobian_unconverged():
    f = lambda s, a: -s + 0.0 * a.sum(-1, keepdim=True)  # I + ∂f/∂s = 0: no Newton step
    s, a = torch.randn(4, 3), torch.randn(4, 2)
    _, converged, _ = solve_broyden(f, s + 1.0, a, s, tolerance=1e-6, max_iterations=5)
    assert not converged.any()


# --------------------------------------------------------------------------------- known dynamics
@pytest.fixture(scope="module")
def pendulum_demos():
    out = {}
    for name in ("pendulum_cont", "pendulum_disc"):
        task = get_task(name)
        env = task.make_env(2, 0)
        out[name] = collect_demonstrations(env, task.make_expert(), 2, 200)
    return out


@pytest.mark.parametrize(
    "task_name,mode,solver",
    [
        ("pendulum_cont", "backtrack", "fixed_point"),
        ("pendulum_cont", "backtrack", "newton"),
        ("pendulum_cont", "disturbed_action", "fixed_point"),
        ("pendulum_cont", "disturbed_action", "newton"),
        ("pendulum_cont", "disturbed_action", "broyden"),
        ("pendulum_disc", "backtrack", "fixed_point"),
        ("pendulum_disc", "disturbed_action", "fixed_point"),
    ],
)
def test_known_dynamics_labels_land_on_expert_states(pendulum_demos, task_name, mode, solver):
    task = get_task(task_name)
    demos = pendulum_demos[task_name]
    tol = 1e-5
    labeler = CorrectiveLabeler(
        residual_from_next_state(task.true_dynamics), mode=mode, solver=solver, num_draws=2, action_noise=1e-2,
        tolerance=tol, action_low=task.action_low, action_high=task.action_high,
    )
    labels = labeler(demos)
    assert labels["converged"].float().mean() >= 0.95
    accepted = labels[labels["accepted"]]
    error = oracle_label_error(accepted, task.true_dynamics)
    assert (error <= tol * (1 + 1e-3) + 1e-7).all(), float(error.max())
    # corrective: labels whose action differs from the expert's are off the expert states (a disturbed
    # action at a saturated expert torque is clipped back onto it and then labels the expert state itself)
    moved = (accepted["action"] - demos["action"][accepted["source_index"]]).abs().squeeze(-1) > 1e-3
    if mode == "backtrack":
        moved = torch.ones_like(moved)
    assert moved.float().mean() > 0.3
    assert (accepted["distance"][moved] > 0).float().mean() > 0.9


def test_oracle_label_error_of_explicit_labels_is_second_order(pendulum_demos):
    """An explicit BackTrack step on the true map misses the expert state by O(‖f‖·‖∂f/∂s‖), a small fraction of ‖f‖."""
    task = get_task("pendulum_cont")
    demos = pendulum_demos["pendulum_cont"]
    labels = CorrectiveLabeler(residual_from_next_state(task.true_dynamics), mode="backtrack", solver="explicit")(demos)
    error = oracle_label_error(labels, task.true_dynamics)
    assert (error <= 0.5 * labels["distance"] + 1e-6).all()
    assert float(error.mean()) > 0  # but not exact, unlike the implicit solvers


# -------------------------------------------------------------------------------- output structure
@pytest.mark.parametrize("mode", ["backtrack", "disturbed_action"])
def test_output_keys_shapes_and_num_draws(linear_system, mode):
    _, _, f, td = linear_system
    n, draws = td.shape[0], 5
    labels = CorrectiveLabeler(f, mode=mode, solver="fixed_point", num_draws=draws, action_noise=0.1)(td)
    rows = n * draws if mode == "disturbed_action" else n
    assert labels.batch_size == torch.Size([rows])
    assert set(OUT_KEYS) <= set(labels.keys())
    assert labels["observation"].shape == (rows, 3) and labels["action"].shape == (rows, 2)
    assert labels["target_observation"].shape == (rows, 3)
    for key in ("label_error", "distance", "accepted", "converged", "source_index"):
        assert labels[key].shape == (rows,), key
    assert labels["accepted"].dtype == torch.bool and labels["converged"].dtype == torch.bool
    assert labels["source_index"].dtype == torch.int64
    reps = draws if mode == "disturbed_action" else 1
    assert torch.equal(labels["source_index"], torch.arange(n).repeat_interleave(reps))
    torch.testing.assert_close(labels["distance"], (labels["observation"] - td["observation"][labels["source_index"]]).norm(dim=-1))
    assert (labels["label_error"] >= 0).all() and torch.isfinite(labels["label_error"]).all()


def test_label_error_is_local_lipschitz_times_gap(linear_system):
    A, B, f, td = linear_system
    labels = CorrectiveLabeler(f, mode="disturbed_action", solver="newton", num_draws=2, action_noise=0.1, power_iterations=100)(td)
    joint_norm = float(torch.linalg.matrix_norm(torch.cat((A, B), 1), ord=2))
    src = labels["source_index"]
    gap = torch.cat((labels["observation"] - td["observation"][src], labels["action"] - td["action"][src]), -1).norm(dim=-1)
    torch.testing.assert_close(labels["label_error"], joint_norm * gap, rtol=1e-3, atol=1e-7)


def test_disturbed_actions_are_clipped_to_the_box(linear_system):
    _, _, f, td = linear_system
    labels = CorrectiveLabeler(
        f, mode="disturbed_action", solver="explicit", num_draws=4, action_noise=5.0, action_low=-1.0, action_high=1.0
    )(td)
    assert (labels["action"] >= -1.0).all() and (labels["action"] <= 1.0).all()
    assert (labels["action"] == 1.0).any() and (labels["action"] == -1.0).any()
    low, high = torch.tensor([-0.5, -2.0]), torch.tensor([0.5, 2.0])
    labels = CorrectiveLabeler(f, mode="disturbed_action", num_draws=4, action_noise=5.0, action_low=low, action_high=high)(td)
    assert (labels["action"] >= low).all() and (labels["action"] <= high).all()


def test_rejection_by_max_distance(linear_system):
    _, _, f, td = linear_system
    free = CorrectiveLabeler(f, mode="backtrack", solver="fixed_point")(td)
    limit = float(free["distance"].median())
    labels = CorrectiveLabeler(f, mode="backtrack", solver="fixed_point", max_distance=limit)(td)
    assert torch.equal(labels["accepted"], labels["converged"] & (labels["distance"] <= limit))
    assert 0.3 < float(labels["accepted"].float().mean()) < 0.7
    torch.testing.assert_close(labels["observation"], free["observation"])  # rejection only marks


@pytest.mark.parametrize("quantile", [0.25, 0.5, 0.9])
def test_rejection_by_error_quantile(linear_system, quantile):
    _, _, f, td = linear_system
    labels = CorrectiveLabeler(
        f, mode="disturbed_action", solver="fixed_point", num_draws=4, action_noise=0.1, error_quantile=quantile
    )(td)
    n = labels.shape[0]
    kept = float(labels["accepted"].float().mean())
    assert abs(kept - quantile) <= 2.0 / n + 1e-6
    threshold = labels["label_error"][labels["accepted"]].max()
    assert (labels["label_error"][~labels["accepted"]] >= threshold).all()  # the kept ones are the smallest


def test_non_converged_roots_are_marked_and_rejected(linear_system):
    _, _, f, td = linear_system
    labels = CorrectiveLabeler(f, mode="backtrack", solver="fixed_point", max_iterations=1, tolerance=1e-9)(td)
    assert not labels["converged"].any() and not labels["accepted"].any()
    # a non-converged root falls back onto the expert state
    torch.testing.assert_close(labels["observation"], td["observation"])
    labels = CorrectiveLabeler(f, mode="disturbed_action", solver="newton", max_iterations=1, tolerance=1e-12, num_draws=2)(td)
    assert not labels["accepted"][~labels["converged"]].any()


def test_newton_marks_diverging_roots(linear_system):
    """A residual whose root does not exist (s + f(s) = s* has no solution) never converges."""
    _, _, _, td = linear_system
    f = lambda s, a: -s + 1.0 + 0.0 * a.sum(-1, keepdim=True)  # s + f(s) ≡ 1: no root unless s* = 1
    labels = CorrectiveLabeler(f, mode="backtrack", solver="fixed_point", max_iterations=5)(td)
    assert not labels["converged"].any() and not labels["accepted"].any()


def test_invalid_arguments_raise(linear_system):
    _, _, f, _ = linear_system
    with pytest.raises(ValueError, match="mode"):
        CorrectiveLabeler(f, mode="sideways")
    with pytest.raises(ValueError, match="solver"):
        CorrectiveLabeler(f, solver="bisection")
    for q in (1.5, -0.1):
        with pytest.raises(ValueError, match="error_quantile"):
            CorrectiveLabeler(f, error_quantile=q)
    with pytest.raises(ValueError, match="num_draws"):
        CorrectiveLabeler(f, num_draws=0)
    with pytest.raises(ValueError, match="init"):
        CorrectiveLabeler(f, init="halfway")


def test_labels_are_reproducible_by_seed(linear_system):
    _, _, f, td = linear_system
    make = lambda seed: CorrectiveLabeler(f, mode="disturbed_action", num_draws=3, action_noise=0.1, seed=seed)(td)
    assert torch.equal(make(0)["action"], make(0)["action"])
    assert not torch.equal(make(0)["action"], make(1)["action"])


def test_labels_do_not_depend_on_chunk_size(linear_system):
    _, _, f, td = linear_system
    kwargs = dict(mode="disturbed_action", num_draws=3, action_noise=0.1, seed=1)
    whole = CorrectiveLabeler(f, **kwargs)(td)
    chunked = CorrectiveLabeler(f, chunk_size=50, **kwargs)(td)
    torch.testing.assert_close(chunked["action"], whole["action"])
    torch.testing.assert_close(chunked["observation"], whole["observation"])


def test_a_chunk_bounds_the_labels_solved_at_once_with_disturbed_actions_draws_counted(linear_system):
    _, _, f, td = linear_system
    batches = []

    def recording(state, action):
        batches.append(state.shape[0])
        return f(state, action)

    labels = CorrectiveLabeler(recording, mode="disturbed_action", solver="newton", num_draws=3, action_noise=0.1,
                               chunk_size=50)(td)
    assert labels.shape[0] == 3 * td.shape[0] and max(batches) == 48  # 16 transitions x 3 draws a batch


def test_a_progress_bar_counts_the_chunks_and_leaves_the_labels_alone(linear_system, capsys):
    _, _, f, td = linear_system
    quiet = CorrectiveLabeler(f, mode="backtrack", solver="newton", chunk_size=37)(td)
    shown = CorrectiveLabeler(f, mode="backtrack", solver="newton", chunk_size=37, progress=True)(td)
    chunks = -(-td.shape[0] // 37)
    assert f"{chunks}/{chunks}" in capsys.readouterr().err
    assert all(torch.equal(shown[key], quiet[key]) for key in quiet.keys())


def test_chunking_keeps_everything_but_the_draws(linear_system):
    _, _, f, td = linear_system
    whole = CorrectiveLabeler(f, mode="backtrack", solver="newton")(td)
    chunked = CorrectiveLabeler(f, mode="backtrack", solver="newton", chunk_size=37)(td)
    torch.testing.assert_close(chunked["observation"], whole["observation"])
    assert torch.equal(chunked["source_index"], whole["source_index"])


def test_a_label_cap_labels_a_seeded_uniform_sample_and_keeps_source_rows_of_the_demonstrations(pendulum_demos):
    """``labels.max_transitions``: that many expert rows labelled, each label's ``source_index`` the row of the
    full demonstrations it came from; the same seed gives the same sample, another seed another; no cap: all."""
    from omegaconf import OmegaConf

    from ccil_rl.config import compose_config
    from ccil_rl.labels.labeler import sampled_transitions as labelled_transitions
    from ccil_rl.run.stages import generate_labels

    task, demos = get_task("pendulum_cont"), pendulum_demos["pendulum_cont"]
    cfg = compose_config(["task=pendulum_cont", "labels=known_dynamics", "labels.mode=disturbed_action", "labels.num_draws=2",
                          "labels.max_transitions=50"])
    labels, stats = generate_labels(demos, cfg.labels, task, model=None, seed=3)
    assert stats["generated"] == labels.shape[0] == 100
    sources = labels["source_index"]
    assert torch.equal(sources, labelled_transitions(demos.shape[0], 50, 3).repeat_interleave(2))
    assert sources.unique().numel() == 50 and sources.max() > 200  # drawn across both episodes, not the first rows
    nxt = demos["next", "observation"][sources]
    torch.testing.assert_close(labels["target_observation"], nxt)  # DisturbedAction aims at the source's successor
    assert not torch.equal(labelled_transitions(demos.shape[0], 50, 4), labelled_transitions(demos.shape[0], 50, 3))
    assert labelled_transitions(demos.shape[0], demos.shape[0], 3) is None
    OmegaConf.update(cfg, "labels.max_transitions", None)
    assert generate_labels(demos, cfg.labels, task, model=None, seed=3)[0].shape[0] == 2 * demos.shape[0]


# ------------------------------------------------------------------------------ sampled label error
def _model_and_transitions(n: int = 300):
    from tensordict import TensorDict

    torch.manual_seed(0)
    td = TensorDict({"observation": torch.randn(n, 4), "action": torch.randn(n, 2),
                     "next": {"observation": torch.randn(n, 4)}}, [n])
    return ResidualDynamics(4, 2, hidden=(16,)).fit_normalization(td), td


@pytest.mark.parametrize("mode", ["backtrack", "disturbed_action"])
def test_a_sampled_label_error_leaves_the_labels_alone_and_agrees_where_it_is_measured(mode):
    model, td = _model_and_transitions()
    kwargs = dict(mode=mode, num_draws=3, action_noise=0.1, seed=5)
    full = CorrectiveLabeler(model, **kwargs)(td)
    sampled = CorrectiveLabeler(model, error_transitions=50, **kwargs)(td)
    for key in OUT_KEYS:
        if key != "label_error":
            assert torch.equal(full[key], sampled[key]), key
    measured = torch.isfinite(sampled["label_error"])
    draws = 1 if mode == "backtrack" else 3
    assert int(measured.sum()) == 50 * draws  # every draw of a measured transition
    torch.testing.assert_close(sampled["label_error"][measured], full["label_error"][measured], rtol=1e-5, atol=1e-6)


def test_the_label_error_filter_measures_every_label_whatever_the_sample():
    model, td = _model_and_transitions()
    labels = CorrectiveLabeler(model, mode="backtrack", error_quantile=0.5, error_transitions=10)(td)
    assert torch.isfinite(labels["label_error"]).all() and labels["accepted"].float().mean() == pytest.approx(0.5, abs=0.01)
    with pytest.raises(ValueError, match="error_transitions must be at least 1"):
        CorrectiveLabeler(model, error_transitions=0)


def test_a_run_with_a_label_error_sample_has_the_same_labels_and_a_close_mean_figure(pendulum_demos):
    from omegaconf import OmegaConf

    from ccil_rl.run.stages import generate_labels

    task = get_task("pendulum_cont")
    demos = pendulum_demos["pendulum_cont"]  # 400 transitions
    model = ResidualDynamics(task.obs_dim, task.action_dim, hidden=(32,)).fit_normalization(demos)
    lcfg = OmegaConf.create({"dynamics": "learned", "mode": "backtrack", "solver": "explicit", "init": "target",
                             "num_draws": 1, "action_noise": 0.0, "tolerance": 1e-5, "max_iterations": 10,
                             "max_distance": None, "error_quantile": None})
    full, full_stats = generate_labels(demos, lcfg, task, model=model, seed=0)
    sampled, stats = generate_labels(demos, lcfg, task, model=model, seed=0, error_transitions=100)
    assert torch.equal(full["observation"], sampled["observation"]) and torch.equal(full["accepted"], sampled["accepted"])
    assert {k: v for k, v in stats.items() if k != "label_error_mean"} == \
        {k: v for k, v in full_stats.items() if k != "label_error_mean"}
    errors = full["label_error"][full["accepted"]]
    assert abs(stats["label_error_mean"] - full_stats["label_error_mean"]) < 4 * float(errors.std()) / 100 ** 0.5
