"""Offline training through the TorchRL Trainer, the mixed expert/generated buffer, BC learning."""
from __future__ import annotations

import warnings
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict
from torchrl.objectives import BCLoss
from torchrl.record.loggers import CSVLogger

from ccil_rl.data.buffers import make_buffer, make_mixed_buffer
from ccil_rl.modules.policy import make_bc_policy
from ccil_rl.errors import TrainingError
from ccil_rl.training import denormals_flushed, flush_denormals, make_offline_trainer, subnormals_flushed
from ccil_rl.transforms import StateNoise

LOW, HIGH = torch.tensor([-3.0]), torch.tensor([3.0])
W = torch.tensor([[0.8, -0.5, 0.3]])


def _linear_data(n=512, seed=0):
    g = torch.Generator().manual_seed(seed)
    obs = torch.randn(n, 3, generator=g)
    return TensorDict({"observation": obs, "action": obs @ W.T}, batch_size=[n])


def _bc(data, hidden=(32, 32)):
    policy = make_bc_policy(3, 1, LOW, HIGH, hidden=hidden, observations=data["observation"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        loss = BCLoss(policy, loss_function="mse")
    return policy, loss


def _mse(policy, data):
    with torch.no_grad():
        return float((policy.module(data["observation"]) - data["action"]).pow(2).mean())


def test_trainer_runs_the_requested_optimiser_steps():
    data = _linear_data()
    _, loss = _bc(data)
    calls = []
    trainer = make_offline_trainer(
        loss, make_buffer(data), optim_steps=30, batch_size=32, steps_per_iteration=10, progress_bar=False,
        post_optim=lambda: calls.append(1),
    )
    trainer.train()
    assert len(calls) == 30  # post_optim runs after every optimiser step
    steps = {float(state["step"]) for state in trainer.optimizer.state.values()}
    assert steps == {30.0}
    with pytest.raises(ValueError, match="optim_steps"):
        make_offline_trainer(loss, make_buffer(data), optim_steps=0, batch_size=32)


def test_trainer_runs_exactly_optim_steps_when_not_a_multiple():
    data = _linear_data()
    _, loss = _bc(data)
    calls = []
    trainer = make_offline_trainer(
        loss, make_buffer(data), optim_steps=25, batch_size=32, steps_per_iteration=10, progress_bar=False,
        post_optim=lambda: calls.append(1),
    )
    trainer.train()
    assert len(calls) == 25


def test_trainer_reduces_the_bc_loss():
    data = _linear_data()
    policy, loss = _bc(data)
    before = _mse(policy, data)
    make_offline_trainer(loss, make_buffer(data), optim_steps=200, batch_size=64, lr=3e-3, progress_bar=False).train()
    after = _mse(policy, data)
    assert after < 0.1 * before, (before, after)


def _read_scalars(path: Path) -> list[tuple[float, float]]:
    return [tuple(map(float, line.split(","))) for line in path.read_text().splitlines() if line]


def test_trainer_logs_csv_scalars_and_evaluates_periodically(tmp_path):
    data = _linear_data()
    policy, loss = _bc(data)
    logger = CSVLogger(exp_name="bc", log_dir=str(tmp_path))
    steps_done, evaluated_at = [0], []

    def evaluation():
        evaluated_at.append(steps_done[0])
        return {"val_mse": _mse(policy, data)}

    trainer = make_offline_trainer(
        loss, make_buffer(data), optim_steps=50, batch_size=32, steps_per_iteration=10, progress_bar=False,
        logger=logger, post_optim=lambda: steps_done.__setitem__(0, steps_done[0] + 1),
        evaluation=evaluation, evaluation_interval=2,
    )
    trainer.train()
    # every second iteration of 10 steps, and at the last one
    assert evaluated_at == [20, 40, 50]
    scalars = tmp_path / "bc" / "scalars"
    loss_rows = _read_scalars(scalars / "loss_bc.csv")
    assert len(loss_rows) >= 1 and all(torch.isfinite(torch.tensor(v)) for _, v in loss_rows)
    val_rows = _read_scalars(scalars / "val_mse.csv")
    assert len(val_rows) >= 1 and all(v >= 0 for _, v in val_rows)


def test_trainer_logs_every_evaluation(tmp_path):
    data = _linear_data()
    policy, loss = _bc(data)
    logger = CSVLogger(exp_name="bc", log_dir=str(tmp_path))
    calls = []
    trainer = make_offline_trainer(
        loss, make_buffer(data), optim_steps=30, batch_size=32, steps_per_iteration=10, progress_bar=False,
        logger=logger, evaluation=lambda: (calls.append(1), {"val_mse": _mse(policy, data)})[1], evaluation_interval=1,
    )
    trainer.train()
    assert len(calls) == 3
    assert len(_read_scalars(tmp_path / "bc" / "scalars" / "val_mse.csv")) == 3


def _tagged(n, tag, m=1):
    obs = torch.full((n, 3), float(tag))
    return TensorDict({"observation": obs, "action": torch.zeros(n, m), "extra": torch.zeros(n)}, batch_size=[n])


@pytest.mark.parametrize("fraction,batch,expert_rows", [(0.25, 64, 16), (0.5, 33, 16), (0.9, 10, 9)])
def test_mixed_buffer_samples_the_exact_expert_fraction(fraction, batch, expert_rows):
    mixed = make_mixed_buffer(make_buffer(_tagged(100, 1)), _tagged(300, -1), expert_fraction=fraction)
    for _ in range(20):
        sample = mixed.sample(batch)
        assert sample.shape[0] == batch
        assert int((sample["observation"][:, 0] == 1).sum()) == expert_rows
        assert int((sample["observation"][:, 0] == -1).sum()) == batch - expert_rows
    assert set(sample.keys()) == {"observation", "action"}  # no "index" key, no extra keys


def test_mixed_buffer_by_size():
    mixed = make_mixed_buffer(make_buffer(_tagged(100, 1)), _tagged(400, -1), expert_fraction=None)
    sample = mixed.sample(50)
    assert int((sample["observation"][:, 0] == 1).sum()) == 10  # 100 / (100 + 400) of every batch


def test_bc_policy_learns_a_linear_map():
    torch.manual_seed(0)
    train, test = _linear_data(1024, seed=0), _linear_data(256, seed=1)
    policy, loss = _bc(train, hidden=(64, 64))
    make_offline_trainer(loss, make_buffer(train), optim_steps=600, batch_size=128, lr=3e-3, progress_bar=False).train()
    assert _mse(policy, test) < 1e-2 * float(test["action"].var())
    # the policy is an Actor reading observation and writing action, inside the box
    out = policy(TensorDict({"observation": test["observation"]}, batch_size=[256]))
    assert out["action"].shape == (256, 1)


def test_bc_tanh_output_stays_in_the_box():
    data = _linear_data(64)
    policy = make_bc_policy(3, 1, LOW, HIGH, hidden=(8,), tanh_output=True, observations=data["observation"])
    with torch.no_grad():
        for p in policy.parameters():
            p.mul_(100)
        action = policy.module(100 * torch.randn(500, 3))
    assert (action.abs() <= 3.0).all()


def test_obs_std_eps_bounds_how_far_a_barely_varying_input_is_magnified():
    data = _linear_data(64)
    data["observation"][:, 2] = 1e-5 * torch.tensor([1.0, -1.0]).repeat(32)  # varies, but hardly (std ≈ 1e-5)
    plain = make_bc_policy(3, 1, LOW, HIGH, observations=data["observation"]).module.obs_norm
    offset = make_bc_policy(3, 1, LOW, HIGH, obs_std_eps=1e-3, observations=data["observation"]).module.obs_norm
    std = data["observation"].std(0)
    torch.testing.assert_close(plain.scale, std)
    torch.testing.assert_close(offset.scale, std + 1e-3)
    drift = torch.tensor([[0.0, 0.0, 0.01]])
    assert float(plain(drift)[0, 2]) > 50 * float(offset(drift)[0, 2]) > 0  # ~1e3 σ against ~10


def _train_once(seed):
    torch.manual_seed(seed)
    data = _linear_data(256)
    policy, loss = _bc(data)
    make_offline_trainer(loss, make_buffer(data), optim_steps=40, batch_size=32, steps_per_iteration=20, progress_bar=False).train()
    return [p.detach().clone() for p in policy.parameters()]


def test_same_seed_gives_identical_parameters():
    a, b, c = _train_once(0), _train_once(0), _train_once(1)
    assert all(torch.equal(x, y) for x, y in zip(a, b))
    assert not all(torch.equal(x, z) for x, z in zip(a, c))


def test_trainer_checkpoint(tmp_path):
    data = _linear_data(128)
    _, loss = _bc(data)
    ckpt = tmp_path / "ckpt"
    make_offline_trainer(
        loss, make_buffer(data), optim_steps=20, batch_size=16, steps_per_iteration=10, progress_bar=False,
        checkpoint_dir=ckpt, checkpoint_interval=1,
    ).train()
    assert ckpt.is_dir()
    written = [str(p.relative_to(ckpt)) for p in ckpt.rglob("*")]
    assert any("loss_module" in p for p in written) and any("optim" in p for p in written), written


def test_a_non_finite_loss_stops_training_naming_the_stage_and_step():
    data = _linear_data(64)
    data["action"][40] = float("nan")  # reached once a batch contains row 40
    policy, loss = _bc(data)
    before = [p.detach().clone() for p in policy.parameters()]
    trainer = make_offline_trainer(loss, make_buffer(data), optim_steps=50, batch_size=64, progress_bar=False,
                                   stage="bc policy training")
    with pytest.raises(TrainingError, match=r"^bc policy training: non-finite loss at optimiser step 1 \(loss_bc=nan\)"):
        trainer.train()
    assert all(torch.equal(a, b) for a, b in zip(before, policy.parameters())), "no step was taken on the NaN loss"


class _Interrupt(Exception):
    pass


def _train_with_checkpoints(ckpt: Path, *, interrupt_at: int | None = None, noise_seed: int = 3):
    """60 BC steps on noisy observations (a transform with its own generator), checkpointed every 20 steps."""
    torch.manual_seed(0)
    data = _linear_data(256)
    policy, loss = _bc(data)
    noise = StateNoise(0.1, scale=torch.ones(3), seed=noise_seed)
    trainer = make_offline_trainer(
        loss, make_buffer(data, transform=noise), optim_steps=60, batch_size=16, steps_per_iteration=10,
        progress_bar=False, checkpoint_dir=ckpt, checkpoint_interval=1, generators=(noise.generator,),
    )
    steps = []

    def count():
        steps.append(1)
        if interrupt_at is not None and len(steps) == interrupt_at:
            raise _Interrupt

    trainer.register_op("post_optim", count)
    try:
        trainer.train()
    except _Interrupt:
        pass
    return [p.detach().clone() for p in policy.parameters()], len(steps)


def test_training_resumes_from_its_checkpoint_with_the_same_batches_and_noise(tmp_path):
    uninterrupted, _ = _train_with_checkpoints(tmp_path / "a")
    _train_with_checkpoints(tmp_path / "b", interrupt_at=35)  # last checkpoint after step 20
    resumed, steps_after_resume = _train_with_checkpoints(tmp_path / "b")
    assert steps_after_resume == 40
    assert all(torch.equal(x, y) for x, y in zip(uninterrupted, resumed))


def test_flush_denormals_turns_subnormal_arithmetic_into_zeros():
    torch.set_flush_denormal(False)
    try:
        subnormal = torch.tensor([1e-40])
        assert (subnormal * 1.0).item() != 0.0
        assert flush_denormals()
        assert (subnormal * 1.0).item() == 0.0
        assert (torch.tensor([1e-30]) * 1.0).item() != 0.0  # normal floats are untouched
    finally:
        torch.set_flush_denormal(False)


def test_subnormals_are_flushed_inside_the_block_and_the_setting_restored_after():
    torch.set_flush_denormal(False)
    with subnormals_flushed() as supported:
        assert supported and denormals_flushed()
    assert not denormals_flushed()


def test_the_pipeline_runs_with_subnormals_flushed_and_leaves_the_setting_as_it_found_it(monkeypatch):
    import ccil_rl.run as pipeline

    seen = []
    monkeypatch.setattr(pipeline, "_run", lambda cfg, run_dir, wait: seen.append(denormals_flushed()) or {})
    torch.set_flush_denormal(False)
    pipeline.run(None, "unused")
    assert seen == [True] and not denormals_flushed()


def test_a_stage_timer_counts_a_paused_block_in_wall_seconds_but_not_in_cpu_seconds():
    import time

    from ccil_rl.run.timing import StageTimer

    timer = StageTimer()
    with timer("waiting"):
        time.sleep(0.2)  # as a process stopped or waiting for its core: time passes, no CPU is spent
    assert timer.seconds["waiting"] >= 0.2
    assert timer.cpu_seconds["waiting"] < 0.5 * timer.seconds["waiting"]
