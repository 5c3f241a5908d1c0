"""The batched MuJoCo oracle against gymnasium's own one-row step, on rows of the experts' rollouts."""
from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from ccil_rl.envs.mujoco import GYM_IDS, MujocoOracle, make_gym_env, make_mujoco_env
from ccil_rl.errors import ConfigError
from ccil_rl.tasks import get_task


def gymnasium_one_row(task: str, observation: torch.Tensor, action: torch.Tensor, *, cold: bool = True) -> torch.Tensor:
    """The oracle's truth one row at a time through gymnasium: ``set_state((0, obs))`` then ``env.step``; NaN
    where an observed velocity sits at the clip. ``cold`` zeroes the solver's warmstart per row; without it
    each row starts from the warmstart its predecessor left, as the one-row oracle before batching did."""
    env = make_gym_env(task).unwrapped
    env.reset(seed=0)
    nq = env.model.nq
    hidden = env.observation_structure["skipped_qpos"]
    clip = MujocoOracle.VELOCITY_CLIP.get(task)
    obs = observation.double().numpy().reshape(-1, observation.shape[-1])
    act = action.numpy().reshape(-1, action.shape[-1])
    out = np.empty(obs.shape, dtype=np.float32)
    for i in range(obs.shape[0]):
        qvel = obs[i, nq - hidden:]
        if clip is not None and np.abs(qvel).max() >= clip - 1e-6:
            out[i] = np.nan
            continue
        env.set_state(np.concatenate((np.zeros(hidden), obs[i, :nq - hidden])), qvel)
        if cold:
            env.data.qacc_warmstart[:] = 0.0
        out[i] = env.step(act[i])[0]
    return torch.from_numpy(out).reshape(observation.shape)


@lru_cache(maxsize=None)
def expert_rows(task: str) -> tuple[torch.Tensor, torch.Tensor]:
    """300 (observation, action) rows of three expert episodes, shaped [3, 100, dim]."""
    env = make_mujoco_env(task, num_envs=3, seed=0)
    with torch.no_grad():
        rollout = env.rollout(100, get_task(task).make_expert(), break_when_any_done=False)
    return rollout["observation"], rollout["action"]


@pytest.mark.parametrize("task", list(GYM_IDS))
def test_the_batched_oracle_is_bit_identical_to_gymnasiums_step_from_a_cold_solver(task):
    obs, action = expert_rows(task)
    batched = MujocoOracle(task)(obs, action)
    assert batched.shape == obs.shape and batched.dtype == torch.float32
    unknown = torch.isnan(batched).all(-1)
    assert torch.equal(unknown, torch.isnan(batched).any(-1))
    assert unknown.any() == (task in MujocoOracle.VELOCITY_CLIP)  # the experts' episodes reach the clip
    torch.testing.assert_close(batched, gymnasium_one_row(task, obs, action), rtol=0, atol=0, equal_nan=True)


@pytest.mark.parametrize("task", list(GYM_IDS))
def test_the_batched_oracle_matches_the_old_order_dependent_one_to_solver_tolerance(task):
    """The one-row oracle before batching carried the solver's warmstart from row to row; the Newton solver
    (tolerance 1e-8) then lands within ~1e-12 of the cold start in float64, below float32 resolution: the
    float32 figures differ by at most one rounding step (rtol 1e-6), and on these rows not at all."""
    obs, action = expert_rows(task)
    torch.testing.assert_close(MujocoOracle(task)(obs, action), gymnasium_one_row(task, obs, action, cold=False),
                               rtol=1e-6, atol=1e-6, equal_nan=True)


def test_threads_give_the_same_figures():
    obs, action = expert_rows("walker2d")
    torch.testing.assert_close(MujocoOracle("walker2d", threads=2)(obs, action), MujocoOracle("walker2d")(obs, action),
                               rtol=0, atol=0, equal_nan=True)


def test_non_finite_rows_are_unknown_and_the_others_unaffected():
    obs, action = (x[0, :5].clone() for x in expert_rows("ant"))
    obs[1, 3], action[3, 0] = float("nan"), float("inf")
    out = MujocoOracle("ant")(obs, action)
    assert torch.isnan(out[[1, 3]]).all() and torch.isfinite(out[[0, 2, 4]]).all()
    torch.testing.assert_close(out[[0, 2, 4]], gymnasium_one_row("ant", obs[[0, 2, 4]], action[[0, 2, 4]]), rtol=0, atol=0)


def test_an_observation_with_contact_forces_is_refused(monkeypatch):
    from ccil_rl.envs import mujoco

    monkeypatch.setitem(mujoco.GYM_KWARGS, "ant", {"include_cfrc_ext_in_observation": True})
    with pytest.raises(ConfigError, match="contact forces"):
        MujocoOracle("ant")


def test_label_certificates_are_unchanged_by_batching():
    """The certificates' finite differences (2·11 probes per expert point) with the batched oracle give the
    figures of the old one-row oracle, to the float32 rounding step it may move an output by."""
    from ccil_rl.data.demos import load_demonstrations
    from ccil_rl.datasets import paper_data_path
    from ccil_rl.modules.dynamics import ResidualDynamics
    from ccil_rl.robustness import label_certificates
    from ccil_rl.run.stages import generate_labels

    task = get_task("hopper")
    demos = load_demonstrations(paper_data_path("hopper"))[:120]
    torch.manual_seed(0)
    model = ResidualDynamics(11, 3, hidden=(32,)).fit_normalization(demos).requires_grad_(False)
    lcfg = OmegaConf.create({"dynamics": "learned", "mode": "backtrack", "solver": "explicit", "init": "target",
                             "num_draws": 1, "action_noise": 0.0, "tolerance": 1e-5, "max_iterations": 10,
                             "max_distance": None, "error_quantile": None})
    labels, _ = generate_labels(demos, lcfg, task, model=model, seed=0)

    def certificate(truth):
        torch.manual_seed(0)  # the model's power iteration starts from the global generator
        return label_certificates(labels, demos, model, truth, mode="backtrack", solver="explicit", differentiable=False)

    batched = certificate(MujocoOracle("hopper"))
    one_row = certificate(lambda s, a: gymnasium_one_row("hopper", s, a, cold=False))
    assert batched["labels"] > 0 and batched.keys() == one_row.keys()
    for key, value in one_row.items():
        assert batched[key] == (pytest.approx(value, rel=1e-4) if isinstance(value, (dict, float)) else value), key
