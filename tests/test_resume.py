"""A run killed with SIGKILL in the middle of any stage resumes and writes the results of an uninterrupted run;
jobs sharing a run directory compute each seed once, and work on different seeds.

The kills are triggered by the artefacts a stage writes (its first checkpoint, its saved weights), so each
lands while that stage or the next one is running; whatever the exact moment, the resumed results must be
identical to the uninterrupted ones (timings aside).
"""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

import pytest
import torch
from torchrl.checkpoint import Checkpoint

from conftest import REPO_ROOT
from test_cli import _comparable, _describe, run_cli

# long enough training (checkpointed every 100 steps) that a kill lands inside it
OVERRIDES = [
    "task=pendulum_cont", "budget=smoke", "seeds=[0]", "threads=1", "progress=true",
    "budget.max_dynamics_steps=2000", "budget.max_policy_steps=1000", "checkpoint_every=100",
]


def _start(run_dir: Path, *extra: str) -> subprocess.Popen:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO_ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    cmd = [sys.executable, "-m", "ccil_rl", *OVERRIDES, *extra, f"hydra.run.dir={run_dir}"]
    return subprocess.Popen(cmd, cwd=REPO_ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _checkpoint_written(run_dir: Path, name: str) -> Callable[[], bool]:
    return lambda: any(Checkpoint.is_checkpoint(p) for p in run_dir.glob(f"cache/*/seed0/{name}"))


def _kill_when(run_dir: Path, ready: Callable[[], bool], timeout: float = 300) -> str:
    """Start a run, SIGKILL it as soon as ``ready()`` holds, return its stderr."""
    proc = _start(run_dir)
    deadline = time.monotonic() + timeout
    while not ready():
        if proc.poll() is not None:
            pytest.fail(f"the run finished before the kill point\n{proc.stderr.read()[-3000:]}")
        if time.monotonic() > deadline:
            proc.kill()
            pytest.fail("the kill point was never reached")
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    _, err = proc.communicate()
    assert proc.returncode == -signal.SIGKILL
    return err


def _resumed_at(log: str, stage: str) -> tuple[int, int]:
    """(the optimiser step a stage resumed from, its total steps), read from the run's log."""
    match = re.search(rf"{stage}: resuming at optimiser step (\d+)/(\d+)", log)
    assert match, f"{stage} did not resume\n{log[-3000:]}"
    return int(match.group(1)), int(match.group(2))


def _mid_training(log: str, stage: str) -> bool:
    done, total = _resumed_at(log, stage)
    return 0 < done < total


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("uninterrupted")
    proc = _start(run_dir)
    out, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err[-3000:]
    return run_dir


def test_a_run_killed_in_every_stage_resumes_to_identical_results(uninterrupted, tmp_path):
    run_dir = tmp_path / "killed"
    logs = [
        _kill_when(run_dir, _checkpoint_written(run_dir, "dynamics")),  # mid dynamics training
        _kill_when(run_dir, lambda: (run_dir / "seed0_dynamics.pt").exists()),  # labels
        _kill_when(run_dir, _checkpoint_written(run_dir, "bc_policy")),  # mid BC training
        _kill_when(run_dir, _checkpoint_written(run_dir, "noisebc_policy")),  # mid NoiseBC training (noise RNG)
        _kill_when(run_dir, lambda: (run_dir / "seed0_ccil.pt").exists()),  # CCIL evaluation
    ]
    assert _mid_training(logs[1], "dynamics training")
    assert _mid_training(logs[3], "bc policy training")
    assert _mid_training(logs[4], "noisebc policy training")
    final = _start(run_dir)
    _, err = final.communicate(timeout=600)
    assert final.returncode == 0, err[-3000:]
    done, total = _resumed_at(err, "ccil policy training")
    assert done == total  # trained, killed while evaluating

    load = lambda d, name: json.loads((d / name).read_text())
    assert _comparable(load(run_dir, "results.json")) == _comparable(load(uninterrupted, "results.json"))
    a, b = load(run_dir, "seeds/seed0.json"), load(uninterrupted, "seeds/seed0.json")
    for timings in ("timings_s", "cpu_timings_s"):
        a.pop(timings), b.pop(timings)
    assert a == b
    for name in ("dynamics", "bc", "noisebc", "ccil"):
        sd1 = torch.load(run_dir / f"seed0_{name}.pt", weights_only=True)
        sd2 = torch.load(uninterrupted / f"seed0_{name}.pt", weights_only=True)
        assert all(torch.equal(sd1[k], sd2[k]) for k in sd2), name
    assert not list(run_dir.glob("cache/*/seed0")), "a finished seed leaves no intermediate artefacts"


def test_a_changed_config_never_resumes_a_stale_checkpoint(tmp_path):
    run_dir = tmp_path / "changed"
    _kill_when(run_dir, _checkpoint_written(run_dir, "dynamics"))
    proc, _ = run_cli(*OVERRIDES, "dynamics.lr=5e-4", run_dir=run_dir)
    assert proc.returncode == 0, _describe(proc)
    assert "resuming at" not in proc.stderr


def test_concurrent_jobs_on_one_run_directory_compute_each_seed_once(uninterrupted, tmp_path):
    run_dir = tmp_path / "shared"
    jobs = [_start(run_dir, "seeds=[0,1]"), _start(run_dir, "seeds=[0,1]")]
    logs = [job.communicate(timeout=600)[1] for job in jobs]
    assert [job.returncode for job in jobs] == [0, 0], [log[-2000:] for log in logs]
    for seed in (0, 1):
        trained = sum(log.count(f"[pendulum_cont seed {seed}] training the dynamics model") for log in logs)
        assert trained == 1, f"seed {seed} was trained {trained} times"
    seed0 = json.loads((run_dir / "seeds" / "seed0.json").read_text())
    reference = json.loads((uninterrupted / "seeds" / "seed0.json").read_text())
    for timings in ("timings_s", "cpu_timings_s"):
        seed0.pop(timings), reference.pop(timings)
    assert seed0 == reference


def test_a_job_leaves_a_seed_another_job_holds_for_last_and_computes_the_next_one_meanwhile(uninterrupted, tmp_path):
    import fcntl

    run_dir = tmp_path / "shared"
    (run_dir / "cache").mkdir(parents=True)
    with open(run_dir / "cache" / "seed0.lock", "a") as held:  # another job computing seed 0
        fcntl.flock(held, fcntl.LOCK_EX)
        job = _start(run_dir, "seeds=[0,1]")
        deadline = time.monotonic() + 600
        while not (run_dir / "seeds" / "seed1.json").exists():
            assert job.poll() is None, job.communicate()[1][-3000:]
            assert time.monotonic() < deadline, "seed 1 was never computed while seed 0 was held"
            time.sleep(0.1)
        assert not (run_dir / "seeds" / "seed0.json").exists() and job.poll() is None  # waiting for seed 0
        fcntl.flock(held, fcntl.LOCK_UN)
    _, log = job.communicate(timeout=600)
    assert job.returncode == 0, log[-3000:]
    assert log.index("[pendulum_cont seed 1] training") < log.index("[pendulum_cont seed 0] training")
    seed0 = json.loads((run_dir / "seeds" / "seed0.json").read_text())
    reference = json.loads((uninterrupted / "seeds" / "seed0.json").read_text())
    for timings in ("timings_s", "cpu_timings_s"):
        seed0.pop(timings), reference.pop(timings)
    assert seed0 == reference  # computed after another seed in the same process, the same record
    assert json.loads((run_dir / "results.json").read_text())["seeds"] == [0, 1]


def test_a_seed_record_merges_with_the_seeds_an_earlier_file_holds_and_refuses_another_measurement(tmp_path):
    from ccil_rl.artifacts import merge_seed_record

    path = tmp_path / "record.json"
    first = {"task": "t", "run_key": "k", "seeds": [3], "per_seed": {"3": {"x": 1.0}}}
    assert merge_seed_record(path, first, same=("task", "run_key")) == first
    second = {"task": "t", "run_key": "k", "seeds": [1, 3], "per_seed": {"1": {"x": 2.0}, "3": {"x": 5.0}}}
    merged = merge_seed_record(path, {**second, "seeds": [1], "per_seed": {"1": {"x": 2.0}}}, same=("task", "run_key"))
    assert merged["seeds"] == [1, 3] and list(merged["per_seed"]) == ["1", "3"] and merged["per_seed"]["3"] == {"x": 1.0}
    assert merge_seed_record(path, second, same=("task",))["per_seed"]["3"] == {"x": 5.0}  # a seed measured again wins
    with pytest.raises(ValueError, match="measured another run_key"):
        merge_seed_record(path, {**second, "run_key": "other"}, same=("task", "run_key"))


def test_a_field_added_later_keeps_earlier_runs_valid_at_its_old_behaviour_and_changes_the_key_otherwise():
    from omegaconf import OmegaConf

    from ccil_rl.config import Config
    from ccil_rl.run.cache import config_hash

    cfg = OmegaConf.merge(OmegaConf.structured(Config), {"task": {"name": "pendulum_cont"}, "budget": {"name": "smoke"}})
    earlier = OmegaConf.to_container(cfg)
    del earlier["policy"]["obs_std_eps"]  # as a run from before the field existed recorded it
    assert config_hash(OmegaConf.create(earlier)) == config_hash(cfg)
    cfg.policy.obs_std_eps = 1e-3
    assert config_hash(OmegaConf.create(earlier)) != config_hash(cfg)


def test_a_run_that_does_not_wait_computes_the_free_seeds_and_returns_nothing_while_another_job_holds_one(tmp_path):
    """``run(wait=False)``, the selection's work-ahead pass: seed 1 is computed while seed 0 is held, and no results
    file written; once seed 0 is free, the same call finishes the run with the figures of a run that waited."""
    import fcntl

    from ccil_rl.config import compose_config
    from ccil_rl.run import run

    cfg = compose_config(["task=pendulum_cont", "budget=smoke", "seeds=[0,1]", "methods=[ccil]",
                          "budget.eval_episodes=2", "budget.max_policy_steps=5", "progress=false",
                          "logger.backend=none", "threads=1"])
    run_dir = tmp_path / "shared"
    (run_dir / "cache").mkdir(parents=True)
    with open(run_dir / "cache" / "seed0.lock", "a") as held:  # another job computing seed 0
        fcntl.flock(held, fcntl.LOCK_EX)
        assert run(cfg, run_dir, wait=False) is None
    assert (run_dir / "seeds" / "seed1.json").exists() and not (run_dir / "seeds" / "seed0.json").exists()
    assert not (run_dir / "results.json").exists()
    finished = run(cfg, run_dir, wait=False)
    waited = run(cfg, tmp_path / "alone")
    assert finished["seeds"] == [0, 1] and finished["methods"] == waited["methods"]
