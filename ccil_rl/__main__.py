"""Command line: ``python -m ccil_rl task=pendulum_cont budget=smoke hydra.run.dir=DIR``.

With ``--multirun`` each job writes its own run directory; a job that fails writes ``failed.json`` there
(the error in one line) instead of stopping the sweep, and ``python -m ccil_rl.sweep SWEEP_DIR`` aggregates
the finished jobs and lists the failed ones.
"""
from __future__ import annotations

import logging
import sys
import traceback
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig

from ccil_rl.config import register_configs
from ccil_rl.errors import CCILError
from ccil_rl.artifacts import write_json
from ccil_rl.run.aggregate import format_table
from ccil_rl.run import run
from ccil_rl.sweep import FAILED_FILE


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def app(cfg: DictConfig) -> float | None:
    logging.getLogger("torchrl").setLevel(logging.WARNING)
    hydra_cfg = HydraConfig.get()
    run_dir = Path(hydra_cfg.runtime.output_dir)
    try:
        results = run(cfg, run_dir)
    except Exception as err:
        if hydra_cfg.mode != RunMode.MULTIRUN:
            if isinstance(err, CCILError):
                print(f"error: {err}", file=sys.stderr)
                sys.exit(2)
            raise
        message = f"{type(err).__name__}: {err}".splitlines()[0]
        print(f"error: job {hydra_cfg.job.num} ({hydra_cfg.job.override_dirname}): {message}", file=sys.stderr)
        write_json(run_dir / FAILED_FILE, {
            "job": hydra_cfg.job.num, "overrides": list(hydra_cfg.overrides.task), "error": message,
            "traceback": traceback.format_exc(),
        })
        return None
    print(format_table(results))
    print(f"results: {run_dir}/results.json")
    return results["methods"].get("ccil", next(iter(results["methods"].values())))["return_mean"]


def main() -> None:
    register_configs()
    app()


if __name__ == "__main__":
    main()
