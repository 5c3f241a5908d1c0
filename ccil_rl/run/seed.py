"""One seed of a run, as a flat sequence of cached stage calls: the expert's reference, dynamics, labels, each
method's policy and evaluation, robustness."""
from __future__ import annotations

import sys
from functools import cache as cache_once, partial
from pathlib import Path
from typing import Any

from omegaconf import DictConfig
from tensordict import TensorDictBase

from ccil_rl.artifacts import save_tensors
from ccil_rl.methods import get_method
from ccil_rl.run import stages
from ccil_rl.run.cache import SeedCache, dynamics_store, expert_store, holding
from ccil_rl.run.factories import make_logger
from ccil_rl.run.robustness import measure_robustness
from ccil_rl.run.timing import StageTimer
from ccil_rl.tasks import TaskSpec
from ccil_rl.video import record_video


def say(cfg: DictConfig, task: TaskSpec, seed: int, message: str) -> None:
    """A progress line on stderr (with ``progress=true``)."""
    if cfg.progress:
        print(f"[{task.name} seed {seed}] {message}", file=sys.stderr, flush=True)


def run_seed(cfg: DictConfig, task: TaskSpec, demos: TensorDictBase, seed: int, run_dir: Path,
             cache: SeedCache | None = None) -> dict:
    """Everything for one seed: the expert reference, dynamics, labels, the policies and their scores.

    ``cache`` holds this seed's intermediate artefacts (:mod:`ccil_rl.run.cache`); without one nothing is
    checkpointed. Saved weights go to ``run_dir``.
    """
    cache = cache or SeedCache(None)
    timer, log = StageTimer(), partial(say, cfg, task, seed)
    eval_seed = cfg.eval.seed_offset + seed
    result: dict[str, Any] = {"seed": seed, "expert": None, "methods": {}}
    if cfg.data.evaluate_expert and task.make_expert is not None:
        log("evaluating the expert")
        with timer("evaluation"):
            store = expert_store(cfg, seed, cache)  # the seed's cache, or one shared by runs
            with holding(store, cache):
                result["expert"] = store.get_or_compute_json(
                    "expert_evaluation", lambda: stages.evaluate(cfg, task, task.make_expert(), eval_seed))
    labels, model = None, None
    if any(get_method(m).needs_labels for m in cfg.methods):
        if cfg.labels.dynamics == "learned":
            log(f"training the dynamics model ({cfg.dynamics.continuity.name})")
            with timer("dynamics"):
                store = dynamics_store(cfg, demos, seed, cache)  # the seed's cache, or one shared by runs
                with holding(store, cache):
                    model, result["dynamics"], selection = stages.learn_dynamics(
                        cfg, demos, seed, store, make_logger(cfg, run_dir, seed, "dynamics"), log)
                if selection is not None:
                    result["dynamics_selection"] = selection
                save_tensors(run_dir / f"seed{seed}_dynamics.pt", model.state_dict())
        log(f"generating {cfg.labels.mode} labels ({cfg.labels.solver})")
        with timer("labels"):
            labels, result["labels"] = cache.get_or_compute_labels(
                lambda: stages.generate_labels(demos, cfg.labels, task, model=model, seed=seed,
                                               error_transitions=cfg.budget.max_label_error_transitions,
                                               progress=cfg.progress))
    policies, steps = {}, {}
    for method in cfg.methods:
        log(f"training {method}")
        with timer("policies"):
            policies[method], steps[method] = stages.train_policy(
                method, demos, labels, cfg, task, seed=seed, logger=make_logger(cfg, run_dir, seed, method),
                progress=cfg.progress, evaluation=stages.validation_probe(cfg, task, seed),
                checkpoint_dir=cache.path(f"{method}_policy"))
        save_tensors(run_dir / f"seed{seed}_{method}.pt", policies[method].state_dict())
    log("evaluating the policies")
    with timer("evaluation"):
        # one blocked evaluation of every policy, made at the first method whose scores are not cached yet
        evaluations = cache_once(partial(stages.evaluate_methods, cfg, task, policies, eval_seed))
        for method in cfg.methods:
            scores = cache.get_or_compute_json(f"{method}_evaluation", lambda: evaluations()[method])
            result["methods"][method] = {**scores, "optim_steps": steps[method]}
    if cfg.video:
        for method, policy in policies.items():
            record_video(task, policy, run_dir / "videos" / f"seed{seed}_{method}.gif", seed=eval_seed,
                         steps=stages.episode_steps(cfg, task))
    if cfg.robustness.enabled:
        log("measuring robustness")
        with timer("robustness"):
            parts = StageTimer()
            result["robustness"], certificate = measure_robustness(cfg, task, policies, labels, model, demos, eval_seed,
                                                                   parts)
            if certificate is not None:
                result["labels"]["certificate"] = certificate
        result["stage_parts_s"] = {"robustness": dict(parts.seconds)}
    result["timings_s"] = dict(timer.seconds)
    result["cpu_timings_s"] = dict(timer.cpu_seconds)
    return result
