"""Run one bad-input case in process, as the CLI would, and return its one-line error."""
from __future__ import annotations

from pathlib import Path

from hydra import compose, initialize_config_dir
from hydra.errors import HydraException
from omegaconf.errors import OmegaConfBaseException

from ccil_rl.config import register_configs
from ccil_rl.errors import CCILError
from ccil_rl.run import run

ROOT = Path(__file__).resolve().parents[1]
BASE = ["task=pendulum_cont", "budget=smoke", "seeds=[0]", "progress=false", "logger.backend=none"]


def run_case(overrides: list[str], tmp: Path) -> str:
    """The error line a run with ``overrides`` stops with (``<tmp>`` for the case's folder); '' if none."""
    run_dir = tmp / "run"
    hydra_overrides = [o for o in overrides if o.startswith("hydra.run.dir=")]
    if hydra_overrides:
        run_dir = Path(hydra_overrides[0].split("=", 1)[1])
    overrides = [o for o in overrides if not o.startswith("hydra.")]
    register_configs()
    try:
        with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
            cfg = compose("config", overrides=BASE + overrides)
        run(cfg, run_dir)
    except CCILError as err:
        return str(err).replace(str(tmp), "<tmp>")
    except (HydraException, OmegaConfBaseException) as err:
        return str(err).splitlines()[0].replace(str(tmp), "<tmp>")
    return ""
