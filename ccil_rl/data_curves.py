"""Data-efficiency curves: every method at several demonstration counts, every other setting fixed.

``python -m ccil_rl.data_curves task=hopper 'demos=[1,2,5,10,25,50]' 'seeds=[100,101,102,103,104,105]' budget=paper``

Not :mod:`ccil_rl.curves`, a run's learning curves against optimiser steps: this is each method's final score
against the number of demonstration episodes. The arguments are Hydra overrides of ``python -m ccil_rl``, plus
``demos=[...]`` (the counts), ``dir=`` (the curve folder, default ``runs/curves/<task>``) and ``out=`` (default
``results/curves/<task>.json``). Each count is one ordinary pipeline run (:func:`ccil_rl.run.run`) of the
config composed from the overrides with ``task.demos=<n>``, in ``<dir>/demos<n>/``, so a killed curve started
again resumes from the seeds' caches; the task's config fixes every other setting, none is chosen per count.
Jobs started on the same ``dir=`` share the work: each first computes every count's seeds no other job is
computing, then waits for the ones still held.
Where the task collects its own demonstrations a count is that many expert episodes (F1TENTH: laps from different
starts); counts beyond the budget's cap or a data file's episodes stop the curve with one line before anything runs.
The uniform random policy is measured once on the curve's evaluation seeds (:mod:`ccil_rl.references`) and
kept in the curve folder. The file's layout is :class:`ccil_rl.curve_schema.Curve`; the report draws it
(:mod:`ccil_rl.report.data_curves`).
"""
from __future__ import annotations

import logging
import sys
from pathlib import Path
from typing import Any, Sequence

from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.errors import HydraException
from omegaconf import DictConfig, OmegaConf

from ccil_rl.artifacts import read_json, write_json
from ccil_rl.config import compose_config, validate_config
from ccil_rl.curve_schema import Curve, CurvePoint
from ccil_rl.data.demos import num_episodes
from ccil_rl.errors import CCILError, ConfigError, check
from ccil_rl.methods import METHODS
from ccil_rl.references import measure_random_reference
from ccil_rl.run import run
from ccil_rl.run.cache import short_hash
from ccil_rl.run.stages import prepare_demonstrations
from ccil_rl.run.task import make_task

ROOT = Path(__file__).resolve().parents[1]
CURVE_VERSION = 1
CURVE_KEYS = ("demos", "dir", "out")  # the command's own arguments; every other one is a config override
RUN_CLOCK = ("demos", "total")  # timings_s figures of one invocation's wall-clock, not of the point's compute


def parse_arguments(argv: Sequence[str]) -> tuple[list[int], str | None, str | None, list[str]]:
    """``(counts, dir, out, config overrides)`` of the command line; a one-line :class:`ConfigError` naming the
    field for counts that are not distinct positive integers or a ``task.demos`` the curve would overwrite."""
    parser = OverridesParser.create()
    own: dict[str, Any] = {}
    overrides = []
    for arg in argv:
        key = arg.split("=", 1)[0]
        if key in CURVE_KEYS:
            try:
                own[key] = parser.parse_override(arg).value()
            except HydraException as err:
                raise ConfigError(f"{key}: cannot read {arg!r} ({str(err).splitlines()[0]})") from None
        elif key.lstrip("+~") == "task.demos":
            raise ConfigError("task.demos: set by the curve for each count; give the counts as demos=[...]")
        else:
            overrides.append(arg)
    counts = own.get("demos")
    check(isinstance(counts, list) and len(counts) > 0 and all(type(n) is int and n > 0 for n in counts)
          and len(set(counts)) == len(counts),
          "demos", "a non-empty list of distinct positive integers, e.g. demos=[1,2,5]", counts)
    return sorted(counts), own.get("dir"), own.get("out"), overrides


def compose_points(overrides: list[str], counts: list[int]) -> dict[int, DictConfig]:
    """The validated config of every count: the overrides with ``task.demos=<n>``, and ``task.demos`` the field the
    curve varies against the task's selection record (``protocol.varied``), so held-out seeds run the recorded
    settings at every count."""
    varied = [] if any(o.split("=", 1)[0].lstrip("+~") == "protocol.varied" for o in overrides) else \
        ["protocol.varied=[task.demos]"]
    configs = {n: compose_config([*overrides, *varied, f"task.demos={n}"]) for n in counts}
    for cfg in configs.values():
        validate_config(cfg)
    return configs


def check_counts(configs: dict[int, DictConfig]) -> None:
    """A one-line :class:`ConfigError` unless every count gets exactly that many episodes and the same dynamics
    model configuration: the budget's cap and a data file's size bound the counts, and bound-based model
    selection would choose a model per count."""
    largest = configs[max(configs)]
    mode = largest.dynamics.selection.mode
    check(mode == "fixed", "dynamics.selection.mode", "'fixed' in a curve (the task's configured model at every "
          "count; 'bound' chooses one per count)", mode)
    cap = largest.budget.demos
    too_many = [n for n in configs if cap is not None and n > cap]
    if too_many:
        raise ConfigError(f"demos: {too_many} exceed budget.demos={cap} of budget '{largest.budget.name}'")
    if largest.data.source != "expert":  # a file or dataset holds a fixed number of episodes
        held = num_episodes(prepare_demonstrations(largest, make_task(largest)))
        too_many = [n for n in configs if n > held]
        if too_many:
            raise ConfigError(f"demos: {too_many} exceed the {held} episodes data.source={largest.data.source} "
                              f"holds for task '{largest.task.name}'")


def random_reference(results: dict, shared: dict, curve_dir: Path) -> dict:
    """The random policy's reference on the evaluation seeds of ``results`` (the same at every count), measured
    once and kept in ``curve_dir`` under a key of the curve's shared config ``shared`` and seeds."""
    path = curve_dir / f"random-{short_hash({'config': shared, 'seeds': results['seeds']})}.json"
    reference = read_json(path)
    if reference is None:
        reference = measure_random_reference(results)
        write_json(path, reference)
    return reference


def curve_point(n: int, run_dir: Path, results: dict) -> CurvePoint:
    """The curve's record of the run of ``n`` demonstrations."""
    return {
        "demos": n,
        "run_dir": str(run_dir),
        "demonstrations": results["demonstrations"],
        "expert": results["expert"],
        "methods": {m: {"per_seed": row["per_seed"]} for m, row in results["methods"].items()},
        "labels": results["labels"],
        "compute_s": {k: v for k, v in results["timings_s"].items() if k not in RUN_CLOCK},
        "protocol": results.get("protocol"),
        "environment": results["environment"],
    }


def progress_line(i: int, total: int, point: CurvePoint) -> str:
    """``[i/total] demos=n: each method's mean return over seeds, the point's compute and its run folder``."""
    means = ", ".join(f"{METHODS[m].display} {sum(r['return_mean'] for r in row['per_seed']) / len(row['per_seed']):.4g}"
                      for m, row in point["methods"].items())
    return (f"[{i}/{total}] demos={point['demos']}: {means} (mean return; {point['compute_s']['seeds_total']:.0f} s "
            f"compute) -> {point['run_dir']}")


def data_curve(argv: Sequence[str]) -> tuple[Curve, Path]:
    """Run every point of the curve the command line describes; return the curve and the file it was written to."""
    counts, dir_arg, out_arg, overrides = parse_arguments(argv)
    configs = compose_points(overrides, counts)
    check_counts(configs)
    task = configs[counts[0]].task.name
    curve_dir = Path(dir_arg or f"runs/curves/{task}")
    out = Path(out_arg or ROOT / "results" / "curves" / f"{task}.json")
    finished: dict[int, CurvePoint] = {}
    for wait in (False, True):  # every count's free seeds first, so jobs sharing the folder never queue on one seed
        for n in counts:
            run_dir = curve_dir / f"demos{n}"
            if n in finished or (results := run(configs[n], run_dir, wait=wait)) is None:
                continue
            finished[n] = curve_point(n, run_dir, results)
            print(progress_line(len(finished), len(counts), finished[n]), file=sys.stderr, flush=True)
    points = [finished[n] for n in counts]
    shared = OmegaConf.to_container(configs[counts[0]], resolve=True)
    shared["task"]["demos"] = None
    curve: Curve = {"version": CURVE_VERSION, "task": task, "budget": results["budget"], "seeds": results["seeds"],
                    "demos": counts, "overrides": overrides, "config": shared,
                    "random": random_reference(results, shared, curve_dir), "points": points}
    write_json(out, curve)
    return curve, out


def main(argv: list[str] | None = None) -> int:
    """The command line; exit status 2 with one ``error:`` line for a bad argument or config value."""
    logging.getLogger("torchrl").setLevel(logging.WARNING)
    try:
        curve, out = data_curve(sys.argv[1:] if argv is None else argv)
    except (CCILError, HydraException) as err:
        print(f"error: {str(err).splitlines()[0]}", file=sys.stderr)
        return 2
    print(f"curve: {out} ({len(curve['points'])} counts; `python -m ccil_rl.report` draws it)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
