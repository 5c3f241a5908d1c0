"""Robustness figures: the label-action error, perturbation sweeps, and the Theorem 4.2/4.3 label certificates."""
from __future__ import annotations

import json

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule

from ccil_rl.data.buffers import DYNAMICS_KEYS, make_buffer
from ccil_rl.labels.labeler import CorrectiveLabeler
from ccil_rl.modules.dynamics import ResidualDynamics, make_dynamics_module
from ccil_rl.objectives.dynamics import DynamicsLoss
from ccil_rl.robustness import label_action_error, label_certificates, perturbation_sweep
from ccil_rl.training import make_offline_trainer

from test_cli import COMMON, _describe, run_cli


def _policy(fn):
    return TensorDictModule(fn, in_keys=["observation"], out_keys=["action"])


def _labels(n=6):
    obs = torch.randn(n, 3)
    return TensorDict({"observation": obs, "action": obs[:, :1].clone(), "accepted": torch.arange(n) % 3 != 0}, [n])


def test_label_action_error_is_the_distance_to_the_label_actions_on_accepted_labels():
    labels = _labels()
    assert label_action_error(_policy(lambda o: o[:, :1]), labels)["mean"] == pytest.approx(0.0)
    out = label_action_error(_policy(lambda o: o[:, :1] + 0.5), labels)
    assert out["labels"] == 4 and out["mean"] == pytest.approx(0.5) and out["max"] == pytest.approx(0.5)
    labels["accepted"][:] = False
    assert label_action_error(_policy(lambda o: o[:, :1]), labels) == {"labels": 0, "mean": None, "p50": None,
                                                                        "p90": None, "p99": None, "max": None}


def test_the_perturbation_sweep_varies_one_kind_at_a_time():
    calls = []

    def evaluate(kind, size):
        calls.append((kind, size))
        return {"return_mean": -size, "success_rate": None}

    sweep = perturbation_sweep(evaluate, {"observation": [0.0, 0.1], "kick": [0.0, 1.0]})
    assert calls == [("observation", 0.0), ("observation", 0.1), ("kick", 1.0)]  # size 0 is measured once
    assert sweep == {"observation_levels": [0.0, 0.1], "observation_return_mean": [0.0, -0.1],
                     "observation_success_rate": [None, None],
                     "kick_levels": [0.0, 1.0], "kick_return_mean": [0.0, -1.0], "kick_success_rate": [None, None]}


@pytest.fixture(scope="module")
def linear_model():
    """A smooth model of a linear residual system fitted on 512 transitions, and the system's next-state map."""
    g = torch.Generator().manual_seed(0)
    A, B = 0.2 * torch.randn(3, 3, generator=g), 0.3 * torch.randn(3, 1, generator=g)
    next_state = lambda s, a: s + s @ A.T + a @ B.T
    s, a = torch.randn(512, 3, generator=g), torch.randn(512, 1, generator=g)
    demos = TensorDict({"observation": s, "action": a, "next": {"observation": next_state(s, a)}}, [512])
    torch.manual_seed(0)
    model = ResidualDynamics(3, 1, hidden=(32, 32), activation="tanh").fit_normalization(demos)
    loss = DynamicsLoss(make_dynamics_module(model))
    make_offline_trainer(loss, make_buffer(demos, keys=DYNAMICS_KEYS), optim_steps=600, batch_size=128,
                         lr=3e-3, progress_bar=False).train()
    return model.requires_grad_(False), demos, next_state


@pytest.mark.parametrize("mode,solver", [("backtrack", "fixed_point"), ("backtrack", "explicit"),
                                         ("disturbed_action", "fixed_point")])
def test_labels_of_a_continuous_system_stay_within_their_certificate(linear_model, mode, solver):
    model, demos, next_state = linear_model
    labels = CorrectiveLabeler(model, mode=mode, solver=solver, num_draws=3, action_noise=0.05)(demos)
    cert = label_certificates(labels, demos, model, next_state, mode=mode, solver=solver)
    assert cert["theorem"] == ("4.2" if mode == "backtrack" else "4.3")
    assert cert["labels"] == int(labels["accepted"].sum()) > 0
    assert cert["within_bound_fraction"] >= 0.99, cert
    assert 0 < cert["measured"]["mean"] <= cert["bound"]["mean"]


def test_finite_differences_give_the_jacobian_norm_that_autograd_gives():
    from ccil_rl.robustness import finite_difference_norm
    from ccil_rl.modules.lipschitz import jacobian_spectral_norm

    g = torch.Generator().manual_seed(0)
    W, x, a = torch.randn(4, 3, generator=g, dtype=torch.float64), torch.randn(50, 3, generator=g, dtype=torch.float64), \
        torch.randn(50, 1, generator=g, dtype=torch.float64)
    fn = lambda s, u: torch.tanh(s @ W.T) * (1 + u)
    reference = jacobian_spectral_norm(lambda s: fn(s, a), x, iterations=200, generator=g)
    assert torch.allclose(finite_difference_norm(fn, x, a, chunk=7), reference, rtol=1e-5)
    undetermined = lambda s, u: torch.where(s[:, :1] > 0, fn(s, u), float("nan"))
    norms = finite_difference_norm(undetermined, x, a)
    assert torch.isnan(norms[x[:, 0] > 0.01]).sum() == 0 and torch.isnan(norms[x[:, 0] < -0.01]).all()


def test_the_certificate_of_a_gradient_free_truth_matches_the_autograd_one(linear_model):
    model, demos, next_state = linear_model
    labels = CorrectiveLabeler(model, mode="backtrack", solver="fixed_point")(demos)
    exact = label_certificates(labels, demos, model, next_state, mode="backtrack", solver="fixed_point")
    no_grad = lambda s, a: next_state(s.detach(), a.detach())
    fd = label_certificates(labels, demos, model, no_grad, mode="backtrack", solver="fixed_point", differentiable=False)
    assert fd["true_lipschitz_from"] == "central finite differences of the simulator" and exact["true_lipschitz_from"] == "autograd"
    assert fd["labels"] == exact["labels"] and fd["undetermined"] == 0
    assert fd["true_state_lipschitz_mean"] == pytest.approx(exact["true_state_lipschitz_mean"], rel=1e-3)
    assert fd["within_bound_fraction"] == pytest.approx(exact["within_bound_fraction"], abs=0.01)


def test_a_discontinuity_between_a_label_and_its_expert_point_breaks_the_certificate(linear_model):
    model, demos, next_state = linear_model
    labels = CorrectiveLabeler(model, mode="backtrack", solver="fixed_point")(demos)
    label, expert = labels["observation"][0, 0], demos["observation"][0, 0]
    wall = (label + expert) / 2  # a jump in the true dynamics between label 0 and its expert point
    jumping = lambda s, a: next_state(s, a) + (s[..., :1] > wall).float() * torch.tensor([1.0, 0.0, 0.0])
    cert = label_certificates(labels, demos, model, jumping, mode="backtrack", solver="fixed_point")
    assert cert["within_bound_fraction"] < 1.0


def test_a_sampled_certificate_estimates_the_full_check_on_that_many_labels(linear_model):
    """``max_labels`` checks a fixed uniform sample: its within-bound fraction lies within three standard errors
    of the full check's, the same labels give the same sample, and the truth sees only the sample's rows."""
    model, demos, next_state = linear_model
    labels = CorrectiveLabeler(model, mode="disturbed_action", solver="fixed_point", num_draws=3, action_noise=0.05)(demos)
    half_off = lambda s, a: next_state(s, a) + (s[..., :1] > 0).float() * 0.3  # a jump across half the space
    full = label_certificates(labels, demos, model, half_off, mode="disturbed_action", solver="fixed_point")
    assert 0.1 < full["within_bound_fraction"] < 0.9 and full["labels"] > 1000
    rows = []
    counting = lambda s, a: (rows.append(s.shape[0]), half_off(s, a))[1]
    sampled = label_certificates(labels, demos, model, counting, mode="disturbed_action", solver="fixed_point",
                                 max_labels=200)
    assert sampled["labels"] == 200 and sampled["accepted"] == full["labels"] == full["accepted"]
    assert max(rows) <= 200
    p = full["within_bound_fraction"]
    assert abs(sampled["within_bound_fraction"] - p) < 3 * (p * (1 - p) / 200) ** 0.5
    again = label_certificates(labels, demos, model, half_off, mode="disturbed_action", solver="fixed_point",
                               max_labels=200)
    assert again == sampled


def test_robustness_lands_in_results_json(tmp_path):
    proc, _ = run_cli("task=pendulum_cont", *COMMON, "seeds=[0]", "robustness.enabled=true", "robustness.episodes=2",
                      "robustness.levels=[0.0,0.1]", run_dir=tmp_path)
    assert proc.returncode == 0, _describe(proc)
    results = json.loads((tmp_path / "results.json").read_text())
    rob = results["robustness"]
    assert set(rob["label_action_error"]) == {"bc", "noisebc", "ccil"}
    assert all(value >= 0 for value in rob["label_action_error"].values())
    ccil = rob["perturbation"]["ccil"]
    assert ccil["observation_levels"] == ccil["action_levels"] == [0.0, 0.1]
    assert len(ccil["action_return_mean"]) == 2 and len(ccil["kick_return_mean"]) == len(ccil["kick_levels"]) == 4
    assert 0.0 <= results["labels"]["certificate_within_bound_fraction"] <= 1.0
    assert results["labels"]["per_seed"][0]["certificate"]["theorem"] == "4.3"


@pytest.mark.parametrize("task_name", ["pendulum_cont", "hopper"])
def test_a_kick_changes_the_trajectory_from_its_step_on_and_not_before(task_name):
    from torchrl.envs import TransformedEnv

    from ccil_rl.tasks import get_task
    from ccil_rl.transforms import StateKick

    task = get_task(task_name)
    zero = _policy(lambda o: torch.zeros(*o.shape[:-1], task.action_dim))

    def rollout(magnitude):
        env = TransformedEnv(task.make_env(2, 5), StateKick(magnitude, 4, task.kick_velocity, seed=1))
        return env.rollout(8, zero, break_when_any_done=False)["next", "observation"]

    calm, kicked = rollout(0.0), rollout(1.0)
    if task_name == "pendulum_cont":  # the kicked state is this step's next state
        assert torch.equal(calm[:, :3], kicked[:, :3]) and not torch.allclose(calm[:, 4:], kicked[:, 4:])
    else:  # MuJoCo is kicked after this step's observation was read: the next step shows it
        assert torch.equal(calm[:, :4], kicked[:, :4]) and not torch.allclose(calm[:, 4:], kicked[:, 4:])


def _episode_lengths(done: torch.Tensor) -> list[list[int]]:
    """Per row of a ``[rows, T]`` rollout's done flags, the lengths of its episodes (the last one as far as it got)."""
    lengths = []
    for row in done.reshape(done.shape[0], -1).tolist():
        ends = [t + 1 for t, flag in enumerate(row) if flag]
        starts = [0, *ends]
        lengths.append([end - start for start, end in zip(starts, [*ends, len(row)]) if end > start])
    return lengths


def test_each_row_is_kicked_once_an_episode_at_its_own_step_while_other_rows_restart(monkeypatch):
    """Hopper rows fall at different times and restart (the rollout's partial resets): every episode that reaches
    the kick's step is kicked there once, and the restarts of other rows neither delay nor repeat it."""
    from torchrl.envs import TransformedEnv

    from ccil_rl import transforms
    from ccil_rl.tasks import get_task

    task = get_task("hopper")
    kicked_rows = []
    monkeypatch.setattr(transforms, "kick_qvel", lambda sub_envs, magnitude, generator: kicked_rows.append(len(sub_envs)))
    wobble = _policy(lambda o: 0.2 * torch.sin(7 * o[..., :task.action_dim]))
    env = TransformedEnv(task.make_env(10, 0), transforms.StateKick(1.0, 60, task.kick_velocity, seed=0))
    rollout = env.rollout(300, wobble, break_when_any_done=False)  # the kick itself is left out: calm episodes
    lengths = _episode_lengths(rollout["next", "done"])
    assert any(length[0] < 60 for length in lengths) and any(length[0] >= 60 for length in lengths)
    assert sum(kicked_rows) == sum(length >= 60 for row in lengths for length in row)


def test_an_aggregate_says_kicks_were_counted_per_row_only_when_every_seed_did():
    from ccil_rl.run.aggregate import aggregate_robustness

    def seed(number: int, per_row: bool) -> dict:
        figures = {"label_action_error": None, "label_action_error_caveat": "",
                   "perturbation": {"bc": {"kick_levels": [0.0, 1.0], "kick_return_mean": [1.0, 0.5]}}}
        return {"seed": number, "robustness": {**figures, **({"kicks_per_row": True} if per_row else {})}}

    assert aggregate_robustness([seed(0, True), seed(1, True)])["kicks_per_row"] is True
    assert "kicks_per_row" not in aggregate_robustness([seed(0, True), seed(1, False)])


def test_robustness_of_a_finished_run_from_its_saved_policies(tmp_path):
    import subprocess
    import sys

    from conftest import REPO_ROOT

    run_dir = tmp_path / "run"
    proc, _ = run_cli("task=pendulum_cont", *COMMON, "seeds=[0]", run_dir=run_dir)
    assert proc.returncode == 0, _describe(proc)
    assert json.loads((run_dir / "results.json").read_text())["robustness"] is None
    done = subprocess.run([sys.executable, "-m", "ccil_rl.diagnose", "robustness", str(run_dir),
                           "--results", str(run_dir / "results.json"), "--raw", str(run_dir / "seeds"), "--episodes", "2"],
                          cwd=REPO_ROOT, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    results = json.loads((run_dir / "results.json").read_text())
    assert set(results["robustness"]["label_action_error"]) == {"bc", "noisebc", "ccil"}
    assert results["robustness"]["measured_after_the_run"].startswith("python -m ccil_rl.diagnose robustness ")
    assert results["labels"]["per_seed"][0]["certificate"]["labels"] == results["labels"]["accepted"]
    seed = json.loads((run_dir / "seeds" / "seed0.json").read_text())
    assert seed["robustness"]["perturbation"]["bc"]["kick_levels"] == [0.0, 0.3, 1.0, 3.0]
    assert seed["robustness"]["kicks_per_row"] and results["robustness"]["kicks_per_row"]  # the report marks neither

    # certificates alone: the robustness figures stay as recorded
    for r in (results, seed):
        r["labels"].pop("certificate", None), r["labels"].pop("certificate_within_bound_fraction", None)
    results["labels"]["per_seed"][0].pop("certificate")
    (run_dir / "results.json").write_text(json.dumps(results))
    (run_dir / "seeds" / "seed0.json").write_text(json.dumps(seed))
    again = subprocess.run([sys.executable, "-m", "ccil_rl.diagnose", "robustness", str(run_dir),
                            "--results", str(run_dir / "results.json"), "--raw", str(run_dir / "seeds"),
                            "--only-certificates"], cwd=REPO_ROOT, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr[-3000:]
    certified = json.loads((run_dir / "results.json").read_text())
    assert certified["robustness"] == results["robustness"]
    assert certified["labels"]["per_seed"][0]["certificate"]["labels"] == results["labels"]["accepted"]
    assert 0.0 <= certified["labels"]["certificate_within_bound_fraction"] <= 1.0
    assert json.loads((run_dir / "seeds" / "seed0.json").read_text())["labels"]["certificate"]["theorem"] == "4.3"
