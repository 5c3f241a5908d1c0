"""Choose a task's settings on development seeds: ``python -m ccil_rl.protocol.select task=T budget=B [OVERRIDE ...]``.

The axes of ``protocol.candidates`` are decided in order. Each option of an axis runs as an ordinary pipeline
run (its own directory under ``--runs``, so a killed selection resumes) on ``protocol.development_seeds`` with
evaluation episodes from ``protocol.development_seed_offset``, training only the axis' judge, with the winners of
the earlier axes fixed; the option of highest mean development return wins (the first listed on a tie). An option
that composes to a run already made for the same judge (the task's own label type; an earlier axis' winner, as
the scaler axis' first option) reuses that run's figures, its record saying which (``same_as``: "axis/index"). An
option whose data this machine's memory cannot hold (:class:`~ccil_rl.errors.DoesNotFitError`, raised before
anything trains) is recorded with the reason (``does_not_fit``) and cannot win. Each finished candidate run's
``results.json`` is kept in ``results/selection/in-progress/<task>[-<data>]/`` until the record is written, and
reused when it is the same run, so a selection survives the loss of its run folders. Jobs started on one
``--runs`` folder share an axis: each first computes the seeds of its options that no other job is computing,
then waits for the rest (:func:`work_ahead`). The runs share one ``shared_cache``: the demonstrations are
collected once, each seed's dynamics model is trained once for every labels candidate, and each seed's expert is
evaluated once for every candidate. The record goes to
``results/selection/<task>[-<data>].json`` under ``protocol`` (other keys of an existing record, e.g. the D.3
dynamics choice, are kept); the winners' settings then go into the task's YAML, which a test checks against the
record.
"""
from __future__ import annotations

import argparse
import json
import logging
import shutil
import statistics
import sys
from functools import partial
from pathlib import Path
from typing import Callable

from omegaconf import DictConfig

from ccil_rl.artifacts import read_json, write_json
from ccil_rl.config import compose_config
from ccil_rl.errors import DoesNotFitError
from ccil_rl.protocol.candidates import Axis, axes_from_config
from ccil_rl.protocol.guard import PUBLISHED_BUDGETS
from ccil_rl.protocol.record import ROOT, record_path, result_settings, same_development_run
from ccil_rl.run import run
from ccil_rl.run.aggregate import environment_info


def development_overrides(cfg: DictConfig, shared_cache: Path) -> list[str]:
    """What turns a run into a development run of the selection: the development seeds and episodes, the shared
    cache, and none of the figures the choice does not read (robustness, learning-curve probes)."""
    seeds = ",".join(str(s) for s in cfg.protocol.development_seeds)
    return [f"seeds=[{seeds}]", f"eval.seed_offset={cfg.protocol.development_seed_offset}",
            f"shared_cache={shared_cache}", "robustness.enabled=false", "budget.validation_episodes=0"]


def development_return(results: dict, judge: str) -> list[float]:
    """The judge's mean return per development seed."""
    return [seed["return_mean"] for seed in results["methods"][judge]["per_seed"]]


def development_success(results: dict, judge: str) -> float | None:
    """The judge's success rate over the development episodes; None for a task without a success signal."""
    return results["methods"][judge].get("success_rate")


def development_labels(results: dict) -> dict[str, list[int]] | None:
    """How many labels each development seed generated and kept; None for a run without labels. A CCIL
    candidate's return says little about its labels when it kept almost none."""
    per_seed = (results.get("labels") or {}).get("per_seed")
    if not per_seed:
        return None
    return {"generated": [seed["generated"] for seed in per_seed], "accepted": [seed["accepted"] for seed in per_seed]}


def finished_or_run(cfg: DictConfig, run_dir: Path, judge: str, kept: Path | None,
                    execute: Callable[[DictConfig, Path], dict | None]) -> tuple[dict | None, bool]:
    """The results of candidate run ``cfg`` and whether they are the copy kept at ``kept`` (when it is that very
    run); else ``execute``'s, then kept there, so that a selection whose run folders are lost resumes from them
    (None, kept nowhere, when ``execute`` left the run unfinished)."""
    copy = kept_run(kept, cfg, judge)
    if copy is not None:
        return copy, True
    results = execute(cfg, run_dir)
    if kept is not None and results is not None:
        write_json(kept, results)
    return results, False


def kept_run(kept: Path | None, cfg: DictConfig, judge: str) -> dict | None:
    """The results kept at ``kept`` when they are candidate run ``cfg``'s, else None."""
    copy = read_json(kept) if kept is not None else None
    return copy if copy is not None and same_development_run(copy, cfg, judge) else None


def work_ahead(axis: Axis, configs: list[DictConfig], runs: Path, finished: Path | None, made: set[str],
               prepare: Callable[[DictConfig, Path], dict | None], say: Callable[[str], None]) -> None:
    """``prepare`` every option of ``axis`` not made before (``made``: the run keys so far), before any is waited
    for: with a ``prepare`` that skips seeds another job is computing, jobs started on one selection spread over
    the axis' options instead of queueing on one option's last seed."""
    made = set(made)
    for index, (option, cfg) in enumerate(zip(axis.options, configs)):
        key = candidate_key(axis.judge, cfg)
        if key in made:
            continue
        made.add(key)
        kept = None if finished is None else finished / f"{axis.name}-{index}.json"
        if kept_run(kept, cfg, axis.judge) is not None:
            continue
        say(f"{axis.name} {index + 1}/{len(configs)}: {' '.join(option) or '(as configured)'}: "
            f"the seeds no other job is computing")
        try:
            finished_or_run(cfg, runs / axis.name / str(index), axis.judge, kept, prepare)
        except DoesNotFitError:  # recorded when the option's turn comes
            continue


def candidate_key(judge: str, cfg: DictConfig) -> str:
    """What makes two candidate runs the same run: the judge and the settings its results record."""
    return json.dumps([judge, result_settings(cfg)], sort_keys=True)


def select(overrides: list[str], runs: Path, say: Callable[[str], None] = print,
           execute: Callable[[DictConfig, Path], dict] = run, finished: Path | None = None,
           prepare: Callable[[DictConfig, Path], dict | None] | None = None) -> dict:
    """Decide every axis for ``overrides`` (the task and anything fixed beforehand); return the record.
    ``finished``: a folder keeping each finished candidate run's results (``<axis>-<index>.json``), reused when
    the selection runs again. ``prepare``: run on each of an axis' options first (:func:`work_ahead`), its
    finished results kept like ``execute``'s."""
    base = compose_config(overrides)
    axes: list[Axis] = axes_from_config(base.protocol.candidates)
    development = development_overrides(base, runs / "shared")
    fixed: list[str] = []
    decided = []
    already_run: dict[str, tuple[str, dict]] = {}  # (judge, settings) of every run so far -> its run and scores
    for axis in axes:
        configs = [compose_config([*overrides, *fixed, *option, *development, f"methods=[{axis.judge}]"])
                   for option in axis.options]
        if prepare is not None:
            work_ahead(axis, configs, runs, finished, set(already_run), prepare, say)
        scores = []
        for index, (option, cfg) in enumerate(zip(axis.options, configs)):
            key = candidate_key(axis.judge, cfg)
            if key in already_run:  # composes to a run already made (the task's own label type, an earlier winner)
                same_as, earlier = already_run[key]
                scores.append({**earlier, "option": list(option), "same_as": same_as})
                continue
            say(f"{axis.name} {index + 1}/{len(axis.options)}: {' '.join(option) or '(as configured)'}")
            try:
                kept = None if finished is None else finished / f"{axis.name}-{index}.json"
                results, reused = finished_or_run(cfg, runs / axis.name / str(index), axis.judge, kept, execute)
                per_seed = development_return(results, axis.judge)
            except DoesNotFitError as err:  # this machine cannot hold it: recorded, never a winner
                scores.append({"option": list(option), "per_seed": None, "mean": None, "std": None,
                               "success_rate": None, "same_as": None, "labels": None,
                               "does_not_fit": str(err)})
                say(f"{axis.name} {index + 1}/{len(axis.options)}: does not fit ({err})")
                continue
            scores.append({"option": list(option), "per_seed": per_seed, "mean": statistics.fmean(per_seed),
                           "std": statistics.stdev(per_seed) if len(per_seed) > 1 else 0.0,
                           "success_rate": development_success(results, axis.judge), "same_as": None,
                           "labels": development_labels(results)})
            already_run[key] = (f"{axis.name}/{index}", scores[-1])
            labels = scores[-1]["labels"]
            kept_labels = f", labels kept {labels['accepted']}" if labels else ""
            say(f"{axis.name} {index + 1}/{len(axis.options)}: mean development return {scores[-1]['mean']:.4g} "
                f"(per seed {', '.join(f'{r:.4g}' for r in per_seed)}{kept_labels})"
                f"{' from its kept run' if reused else ''}")
        feasible = [i for i, score in enumerate(scores) if score["mean"] is not None]
        if not feasible:
            raise DoesNotFitError(f"protocol.candidates: no option of axis '{axis.name}' fits this machine's memory")
        best = max(feasible, key=lambda i: (scores[i]["mean"], -i))
        fixed += list(axis.options[best])
        decided.append({"axis": axis.name, "judge": axis.judge, "candidates": scores, "winner": best})
        say(f"{axis.name}: {' '.join(axis.options[best]) or '(as configured)'} "
            f"(mean development return {scores[best]['mean']:.4g})")
    chosen = compose_config([*overrides, *fixed])
    return {
        "overrides": list(overrides), "chosen_overrides": fixed, "axes": decided,
        "development_seeds": list(base.protocol.development_seeds),
        "development_seed_offset": base.protocol.development_seed_offset,
        "episodes": base.budget.eval_episodes, "settings": result_settings(chosen), "environment": environment_info(),
    }


def winners_config(cfg: DictConfig) -> str:
    """The config file that fixes a record's winners: the task's YAML, or for another data source the task-and-data
    YAML the config applies after it (docs/protocol.md)."""
    source = cfg.data.source
    return f"conf/task/{cfg.task.name}.yaml" if source == "expert" else f"conf/task_data/{cfg.task.name}_{source}.yaml"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("overrides", nargs="*", help="Hydra overrides: the task and anything fixed beforehand")
    parser.add_argument("--runs", type=Path, default=None, help="run folder (default: runs/selection/<task>)")
    args = parser.parse_args(argv)
    logging.getLogger("torchrl").setLevel(logging.WARNING)
    cfg = compose_config(args.overrides)
    path = record_path(cfg)
    if cfg.budget.name not in PUBLISHED_BUDGETS and not cfg.protocol.records:
        print(f"error: budget={cfg.budget.name}: no held-out run could use this record, which would replace "
              f"{path.relative_to(ROOT)}; select at the budget the held-out seeds run "
              f"(budget={' or budget='.join(PUBLISHED_BUDGETS)}), or write the record elsewhere "
              f"(protocol.records=DIR)", file=sys.stderr)
        return 2
    runs = args.runs or ROOT / "runs" / "selection" / path.stem
    finished = path.parent / "in-progress" / path.stem
    record = select(args.overrides, runs, say=lambda m: print(f"[select {cfg.task.name}] {m}", file=sys.stderr),
                    finished=finished, prepare=partial(run, wait=False))
    write_json(path, {**(read_json(path) or {}), "protocol": record})
    shutil.rmtree(finished, ignore_errors=True)  # the record holds the same figures (another job may have gone first)
    print(f"wrote {path}; set in {winners_config(cfg)}: {' '.join(record['chosen_overrides']) or 'nothing'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
