"""Command line: ``python -m ccil_rl task=pendulum_cont budget=smoke hydra.run.dir=DIR``."""
from __future__ import annotations

import logging
import sys

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from ccil_rl.config import register_configs
from ccil_rl.errors import CCILError
from ccil_rl.pipeline import format_table, run


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def app(cfg: DictConfig) -> float:
    logging.getLogger("torchrl").setLevel(logging.WARNING)
    try:
        results = run(cfg, HydraConfig.get().runtime.output_dir)
    except CCILError as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
    print(format_table(results))
    print(f"results: {HydraConfig.get().runtime.output_dir}/results.json")
    return results["methods"].get("ccil", next(iter(results["methods"].values())))["return_mean"]


def main() -> None:
    register_configs()
    app()


if __name__ == "__main__":
    main()
