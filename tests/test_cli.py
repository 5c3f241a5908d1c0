"""The command line: ``python -m ccil_rl ...`` end to end, results.json, resume, determinism, user errors.

Every run passes ``threads=1`` (a field that does not change results): on a 2-core machine where another
process holds a core, two torch threads make the smoke budget several times slower.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
import torch

from ccil_rl.data.demos import collect_demonstrations, load_demonstrations, save_demonstrations
from ccil_rl.tasks import get_task

from conftest import REPO_ROOT

COMMON = ["budget=smoke", "progress=false", "threads=1"]
SMOKE_SEEDS = [0, 1]
SMOKE_EPISODES = 8


def run_cli(*overrides: str, run_dir: Path, timeout: float = 600) -> tuple[subprocess.CompletedProcess, float]:
    env = dict(os.environ)
    env.pop("HYDRA_FULL_ERROR", None)  # Hydra would print full tracebacks
    env["PYTHONPATH"] = str(REPO_ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    cmd = [sys.executable, "-m", "ccil_rl", *overrides, f"hydra.run.dir={run_dir}"]
    start = time.perf_counter()
    proc = subprocess.run(cmd, cwd=REPO_ROOT, env=env, capture_output=True, text=True, timeout=timeout)
    return proc, time.perf_counter() - start


def _describe(proc: subprocess.CompletedProcess) -> str:
    return f"exit {proc.returncode}\n--- stdout ---\n{proc.stdout[-3000:]}\n--- stderr ---\n{proc.stderr[-5000:]}"


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _is_rate(x) -> bool:
    return x is None or (_is_number(x) and 0.0 <= x <= 1.0)


def check_results(results: dict, task: str, seeds: list[int], episodes: int, methods=("bc", "noisebc", "ccil")) -> None:
    """Every field of the public results.json contract (DESIGN.md), with per-seed rows for every seed."""
    for key in ("task", "seeds", "budget", "config", "environment", "expert", "methods", "labels", "timings_s"):
        assert key in results, key
    assert results["task"] == task
    assert results["seeds"] == seeds
    assert results["budget"] == "smoke"
    assert isinstance(results["config"], dict) and results["config"]["task"]["name"] == task
    env = results["environment"]
    assert isinstance(env["torch"], str) and isinstance(env["torchrl"], str) and isinstance(env["cpu"], str)
    assert isinstance(env["threads"], int) and env["threads"] >= 1
    assert _is_number(results["expert"]["return_mean"]) and _is_rate(results["expert"]["success_rate"])
    assert results["expert"]["success_rate"] >= 0.9  # the pendulum expert swings up
    assert set(results["methods"]) == set(methods)
    for name, m in results["methods"].items():
        assert _is_number(m["return_mean"]) and _is_number(m["return_std"]) and m["return_std"] >= 0, name
        assert _is_rate(m["success_rate"]), name
        rows = m["per_seed"]
        assert [r["seed"] for r in rows] == seeds, name
        for r in rows:
            assert isinstance(r["seed"], int) and _is_number(r["return_mean"]) and _is_rate(r["success_rate"])
            assert isinstance(r["episodes"], int) and r["episodes"] == episodes
        assert m["return_mean"] == pytest.approx(sum(r["return_mean"] for r in rows) / len(rows))
        assert _is_number(m["return_median"]) and m["diverged_fraction"] is None, name  # no divergence declared
    labels = results["labels"]
    assert isinstance(labels["generated"], int) and isinstance(labels["accepted"], int)
    if "ccil" in methods:
        assert labels["generated"] > 0 and 0 < labels["accepted"] <= labels["generated"]
        assert _is_number(labels["label_error_mean"]) and labels["label_error_mean"] >= 0
        assert _is_number(labels["oracle_label_error_mean"])  # the pendulum has true dynamics
    timings = results["timings_s"]
    for key in ("demos", "dynamics", "labels", "policies", "evaluation", "seeds_total", "total"):
        assert _is_number(timings[key]) and timings[key] >= 0, key
    cpu = results["cpu_timings_s"]  # the stages' CPU seconds: what they cost, whatever else ran beside them
    assert {"dynamics", "labels", "policies", "evaluation", "seeds_total"} <= set(cpu)
    assert cpu["seeds_total"] == pytest.approx(sum(v for k, v in cpu.items() if k != "seeds_total"))
    assert cpu["seeds_total"] > 0


@pytest.mark.slow
def test_smoke_metaworld_reports_both_success_rates(tmp_path):
    run = _smoke("metaworld_drawer_close", tmp_path, "seeds=[0]", "task.demos=2", "budget.eval_episodes=2",
                 "logger.backend=none")
    results = run["results"]
    for block in [results["expert"], *results["methods"].values()]:
        assert _is_rate(block["success_rate"]) and _is_rate(block["success_rate_at_end"])
        assert block["success_rate_at_end"] <= block["success_rate"]
    for m in results["methods"].values():
        assert [_is_rate(r["success_rate_at_end"]) for r in m["per_seed"]] == [True]
    assert results["expert"]["success_rate"] == 1.0  # only successful demonstrations, and the same expert


def _comparable(results: dict) -> dict:
    """The results without their timings (wall-clock and CPU seconds)."""
    return {k: v for k, v in results.items() if k not in ("timings_s", "cpu_timings_s")}


def _smoke(task: str, run_dir: Path, *extra: str):
    proc, wall = run_cli(f"task={task}", *COMMON, *extra, run_dir=run_dir)
    assert proc.returncode == 0, _describe(proc)
    results = json.loads((run_dir / "results.json").read_text())
    return {"proc": proc, "wall": wall, "dir": run_dir, "results": results}


@pytest.fixture(scope="module")
def smoke_cont(tmp_path_factory):
    return _smoke("pendulum_cont", tmp_path_factory.mktemp("cont"))


# ---------------------------------------------------------------------------------------- success
def test_smoke_pendulum_cont(smoke_cont):
    check_results(smoke_cont["results"], "pendulum_cont", SMOKE_SEEDS, SMOKE_EPISODES)
    run_dir = smoke_cont["dir"]
    for seed in SMOKE_SEEDS:
        assert (run_dir / "seeds" / f"seed{seed}.json").exists()
    assert (run_dir / "demos.npz").exists()
    assert "Traceback" not in smoke_cont["proc"].stderr
    assert "results:" in smoke_cont["proc"].stdout


def test_a_runs_demonstrations_file_is_the_collected_cache_file_not_a_copy(smoke_cont):
    run_dir = smoke_cont["dir"]
    cached = list((run_dir / "cache").glob("demos-*.npz"))
    assert len(cached) == 1
    assert os.path.samefile(cached[0], run_dir / "demos.npz")


def test_smoke_pendulum_disc_one_seed(tmp_path):
    """The discontinuous task (slack dynamics) end to end; one seed keeps the default suite short."""
    run = _smoke("pendulum_disc", tmp_path / "disc", "seeds=[0]")
    check_results(run["results"], "pendulum_disc", [0], SMOKE_EPISODES)
    assert run["results"]["config"]["dynamics"]["continuity"]["name"] == "slack"


@pytest.mark.slow
def test_smoke_pendulum_disc(tmp_path):
    run = _smoke("pendulum_disc", tmp_path / "disc")
    check_results(run["results"], "pendulum_disc", SMOKE_SEEDS, SMOKE_EPISODES)
    assert run["results"]["config"]["dynamics"]["continuity"]["name"] == "slack"


def test_resume_reuses_finished_seeds(smoke_cont):
    run_dir = smoke_cont["dir"]
    seed_files = [run_dir / "seeds" / f"seed{s}.json" for s in SMOKE_SEEDS]
    stamps = [p.stat().st_mtime_ns for p in seed_files]
    again = _smoke("pendulum_cont", run_dir)
    first, second = smoke_cont["results"], again["results"]
    assert _comparable(second) == _comparable(first)
    assert [p.stat().st_mtime_ns for p in seed_files] == stamps  # not recomputed
    assert second["timings_s"]["total"] < 0.25 * first["timings_s"]["total"]
    assert second["timings_s"]["seeds_total"] == first["timings_s"]["seeds_total"]  # the reused seeds' compute
    assert again["wall"] < smoke_cont["wall"]


def test_pipeline_is_deterministic(smoke_cont, tmp_path):
    """A second run in another directory, of seed 1 alone, gives seed 1's numbers of the first run exactly
    (so a seed's results depend neither on the directory nor on the seeds run before it)."""
    other = _smoke("pendulum_cont", tmp_path / "again", "seeds=[1]")
    load = lambda d: json.loads((d / "seeds" / "seed1.json").read_text())
    first, second = load(smoke_cont["dir"]), load(other["dir"])
    assert first.pop("timings_s").keys() == second.pop("timings_s").keys()
    assert first.pop("cpu_timings_s").keys() == second.pop("cpu_timings_s").keys()
    assert second == first
    assert first["environment"]["cpu"] == smoke_cont["results"]["environment"]["seed_cpus"]["1"]
    a, b = smoke_cont["results"], other["results"]
    for name in a["methods"]:
        assert b["methods"][name]["per_seed"] == [r for r in a["methods"][name]["per_seed"] if r["seed"] == 1]
    assert b["labels"]["per_seed"] == a["labels"]["per_seed"][1:]
    assert b["dynamics"] == a["dynamics"][1:]
    assert b["demonstrations"] == a["demonstrations"]
    d1, d2 = load_demonstrations(smoke_cont["dir"] / "demos.npz"), load_demonstrations(other["dir"] / "demos.npz")
    assert all(torch.equal(d1[k], d2[k]) for k in d1.keys(True, True))
    for name in ("dynamics", "bc", "noisebc", "ccil"):
        sd1 = torch.load(smoke_cont["dir"] / f"seed1_{name}.pt")
        sd2 = torch.load(other["dir"] / f"seed1_{name}.pt")
        assert sd1.keys() == sd2.keys() and all(torch.equal(sd1[k], sd2[k]) for k in sd1), name


def test_user_demonstrations_via_npz(tmp_path):
    task = get_task("pendulum_cont")
    env = task.make_env(6, 7)
    demos = collect_demonstrations(env, task.make_expert(), 6, 100)
    path = save_demonstrations(demos, tmp_path / "user_demos.npz")
    run = _smoke("pendulum_cont", tmp_path / "run", "data.source=npz", f"data.path={path}", "seeds=[0]")
    results = run["results"]
    check_results(results, "pendulum_cont", [0], SMOKE_EPISODES)
    # budget=smoke caps the demonstrations at 4 episodes: the first 4 of the file
    assert results["demonstrations"] == {"episodes": 4, "transitions": 400}
    used = load_demonstrations(run["dir"] / "demos.npz")
    assert torch.equal(used["observation"], demos["observation"][:400])
    assert torch.equal(used["action"], demos["action"][:400])


# ----------------------------------------------------------------------------------------- errors
def _bad_demo_file(path: Path) -> Path:
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(20, 3)).astype(np.float32)
    obs[3, 1] = np.nan
    np.savez(path, observations=obs, actions=rng.uniform(-1, 1, size=(20, 1)).astype(np.float32), episode_lengths=np.array([10, 10]))
    return path


# id -> (overrides, kind, words the message must contain); kind "config": our one-line "error: ..." message;
# kind "hydra": Hydra's own short composition error.
ERROR_CASES = {
    "negative_epochs": (["dynamics.epochs=-1"], "config", ["dynamics.epochs"]),
    "quantile_above_one": (["labels.error_quantile=1.5"], "config", ["labels.error_quantile"]),
    "unknown_task": (["task.name=nope"], "config", ["task.name", "nope", "pendulum_cont", "pendulum_disc"]),
    "bad_label_mode": (["labels.mode=sideways"], "config", ["labels.mode", "sideways"]),
    "missing_npz": (["data.source=npz", "data.path=/nonexistent.npz"], "config", ["data.path", "/nonexistent.npz"]),
    "unknown_key": (["dynamics.lipschitzz=3"], "hydra", ["lipschitzz"]),
    "bad_type": (["dynamics.batch_size=abc"], "hydra", ["batch_size", "abc"]),
    "nan_demos": (["data.source=npz", "data.path={bad_npz}"], "config", ["data.path", "observation", "non-finite"]),
}


@pytest.fixture(scope="module")
def error_runs(tmp_path_factory):
    """All error cases at once, two processes at a time (each pays the torch import)."""
    root = tmp_path_factory.mktemp("errors")
    bad_npz = _bad_demo_file(root / "nan_demos.npz")

    def one(case):
        overrides = [o.format(bad_npz=bad_npz) for o in ERROR_CASES[case][0]]
        return case, run_cli("task=pendulum_cont", *COMMON, *overrides, run_dir=root / case, timeout=300)[0]

    with ThreadPoolExecutor(max_workers=2) as pool:
        return dict(pool.map(one, ERROR_CASES))


@pytest.mark.parametrize("case", list(ERROR_CASES))
def test_bad_input_exits_cleanly(error_runs, case):
    proc = error_runs[case]
    _, kind, words = ERROR_CASES[case]
    assert proc.returncode != 0, _describe(proc)
    assert "Traceback" not in proc.stderr, _describe(proc)
    if kind == "config":
        lines = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
        assert len(lines) == 1, _describe(proc)
        for word in words:
            assert word in lines[0], (word, lines[0])
    else:
        for word in words:
            assert word in proc.stderr, (word, _describe(proc))
    assert not (Path(proc.args[-1].split("=", 1)[1]) / "results.json").exists()


# ------------------------------------------------------------------------- in-process pipeline runs
def compose_cfg(*overrides: str):
    """The CLI's config, composed in-process (the same defaults and schema as ``python -m ccil_rl``)."""
    from hydra import compose, initialize_config_dir

    from ccil_rl.config import register_configs

    register_configs()
    with initialize_config_dir(config_dir=str(REPO_ROOT / "conf"), version_base="1.3"):
        return compose("config", overrides=list(overrides))


TINY = ["budget=smoke", "method=bc", "seeds=[0]", "budget.eval_episodes=2", "budget.max_policy_steps=5", "progress=false", "logger.backend=none"]


def test_resume_notices_a_changed_demonstration_file(tmp_path):
    from ccil_rl.run import run

    task = get_task("pendulum_cont")
    path = tmp_path / "user.npz"
    save_demonstrations(collect_demonstrations(task.make_env(2, 0), task.make_expert(), 2, 50), path)
    cfg = compose_cfg(*TINY, "data.source=npz", f"data.path={path}")
    first = run(cfg, tmp_path / "run")
    save_demonstrations(collect_demonstrations(task.make_env(3, 5), task.make_expert(), 3, 80), path)
    second = run(cfg, tmp_path / "run")
    fresh = run(cfg, tmp_path / "fresh")
    assert second["demonstrations"] == fresh["demonstrations"] != first["demonstrations"]
    assert second["methods"] == fresh["methods"]


def test_missing_logger_backend_is_a_user_error(tmp_path):
    import importlib.util

    from ccil_rl.run import run
    from ccil_rl.errors import CCILError

    if importlib.util.find_spec("tensorboard") is not None:
        pytest.skip("tensorboard is installed here")
    cfg = compose_cfg(*TINY[:-1], "logger.backend=tensorboard")
    with pytest.raises(CCILError, match="logger.backend"):
        run(cfg, tmp_path / "run")


def test_validation_split_always_leaves_training_data(tmp_path):
    from ccil_rl.run import run

    cfg = compose_cfg("budget=smoke", "method=ccil", "seeds=[0]", "progress=false", "logger.backend=none", "data.validation_fraction=0.9")
    result = run(cfg, tmp_path / "run")
    assert result["dynamics"][0]["optim_steps"] > 0