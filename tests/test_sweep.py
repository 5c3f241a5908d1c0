"""Sweeps: Hydra multiruns on the joblib, submitit-local and Ray launchers, cluster launcher configs, aggregation."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate

from ccil_rl.config import register_configs
from ccil_rl.sweep import aggregate_sweep, job_dirs

from conftest import REPO_ROOT

FAST = ["budget=smoke", "budget.eval_episodes=4", "methods=[bc,ccil]", "threads=1", "progress=false",
        "logger.backend=none"]


def multirun(sweep_dir: Path, *overrides: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.run(
        [sys.executable, "-m", "ccil_rl", "--multirun", *overrides, *FAST, f"hydra.sweep.dir={sweep_dir}"],
        cwd=REPO_ROOT, env=env, capture_output=True, text=True, timeout=900,
    )


@pytest.fixture(scope="module")
def joblib_sweep(tmp_path_factory) -> Path:
    sweep_dir = tmp_path_factory.mktemp("joblib") / "sweep"
    proc = multirun(sweep_dir, "task=pendulum_cont,pendulum_disc", "seeds=[0],[1]")
    assert proc.returncode == 0, proc.stderr[-2000:]
    return sweep_dir


def test_joblib_multirun_runs_every_job_and_aggregates(joblib_sweep):
    assert len(job_dirs(joblib_sweep)) == 4
    summary = aggregate_sweep(joblib_sweep)
    assert summary["failed"] == []
    by_task = {c["task"]: c for c in summary["configurations"]}
    assert set(by_task) == {"pendulum_cont", "pendulum_disc"}
    for task, conf in by_task.items():
        assert conf["seeds"] == [0, 1] and len(conf["jobs"]) == 2
        results = json.loads((joblib_sweep / conf["results"]).read_text())
        assert results["task"] == task and results["seeds"] == [0, 1]
        assert [p["seed"] for p in results["methods"]["ccil"]["per_seed"]] == [0, 1]
        assert "ccil_vs_bc" in results["comparisons"]


def test_a_killed_job_is_reported_and_the_rest_still_aggregate(joblib_sweep, tmp_path):
    copy = tmp_path / "sweep"
    shutil.copytree(joblib_sweep, copy)
    killed = job_dirs(copy)[1]
    (killed / "results.json").unlink()
    shutil.rmtree(killed / "seeds")
    summary = aggregate_sweep(copy)
    assert [f["job"] for f in summary["failed"]] == [killed.name]
    seeds = {c["task"]: c["seeds"] for c in summary["configurations"]}
    assert seeds == {"pendulum_cont": [0], "pendulum_disc": [0, 1]}


def test_submitit_local_multirun_reports_a_failed_job_and_keeps_the_others(tmp_path):
    sweep_dir = tmp_path / "sweep"
    proc = multirun(sweep_dir, "hydra/launcher=local_processes", "task=pendulum_cont", "seeds=[0],[1]",
                    "dynamics.continuity.lipschitz=2.0,-1.0")
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = subprocess.run([sys.executable, "-m", "ccil_rl.sweep", str(sweep_dir)], cwd=REPO_ROOT,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 3, result.stderr
    summary = json.loads((sweep_dir / "sweep_summary.json").read_text())
    assert len(summary["failed"]) == 2
    assert all("dynamics.continuity.lipschitz" in f["error"] for f in summary["failed"])
    (conf,) = summary["configurations"]
    assert conf["seeds"] == [0, 1]
    assert "failed: " in result.stderr and "1 configuration(s) from 2 finished job(s); 2 failed" in result.stdout


def _figures(results: dict) -> dict:
    """What a sweep's aggregate reports, without the parts that name machines, jobs or seconds."""
    return {k: v for k, v in results.items() if k not in ("environment", "timings_s", "cpu_timings_s", "jobs")}


@pytest.mark.slow
def test_ray_launcher_multirun_aggregates_as_joblib_does(joblib_sweep, tmp_path):
    """The sweep runs unchanged on the Ray launcher: two jobs as Ray tasks on a local Ray instance that the
    launcher starts (``ray.init`` without an address), aggregated to the same figures as the joblib jobs."""
    pytest.importorskip("ray")
    sweep_dir = tmp_path / "ray"
    proc = multirun(sweep_dir, "hydra/launcher=ray_cluster", "hydra.launcher.ray.init.address=null",
                    "+hydra.launcher.ray.init.num_cpus=2", "+hydra.launcher.ray.init.include_dashboard=false",
                    "hydra.launcher.ray.remote.num_cpus=1", "task=pendulum_cont", "seeds=[0],[1]")
    assert proc.returncode == 0, proc.stderr[-2000:]
    (ray_conf,) = aggregate_sweep(sweep_dir)["configurations"]
    joblib_conf = next(c for c in aggregate_sweep(joblib_sweep)["configurations"] if c["task"] == "pendulum_cont")
    ray_results = json.loads((sweep_dir / ray_conf["results"]).read_text())
    joblib_results = json.loads((joblib_sweep / joblib_conf["results"]).read_text())
    assert ray_results["seeds"] == [0, 1]
    assert _figures(ray_results) == _figures(joblib_results)


@pytest.mark.parametrize("launcher,target", [
    ("parallel", "hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher"),
    ("local_processes", "hydra_plugins.hydra_submitit_launcher.submitit_launcher.LocalLauncher"),
    ("slurm", "hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher"),
    ("ray_cluster", "hydra_plugins.hydra_ray_launcher.ray_launcher.RayLauncher"),
])
def test_launcher_configs_compose_and_instantiate(launcher, target):
    register_configs()
    with initialize_config_dir(config_dir=str(REPO_ROOT / "conf"), version_base="1.3"):
        cfg = compose("config", overrides=[f"hydra/launcher={launcher}"], return_hydra_config=True)
    launcher_cfg = cfg.hydra.launcher
    assert launcher_cfg._target_ == target
    instance = instantiate(launcher_cfg)
    assert type(instance).__module__ + "." + type(instance).__name__ == target


def test_sweep_without_jobs_is_a_one_line_error(tmp_path):
    result = subprocess.run([sys.executable, "-m", "ccil_rl.sweep", str(tmp_path)], cwd=REPO_ROOT,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    assert result.stderr.strip().startswith("error: sweep: no Hydra job directories")
