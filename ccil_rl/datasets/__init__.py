"""Demonstration sets shipped with the package (see ``d4rl/README.md`` for their source and licence)."""
from __future__ import annotations

from pathlib import Path

from ccil_rl.errors import ConfigError

_ROOT = Path(__file__).parent
PAPER_DATA = {
    "hopper": _ROOT / "d4rl" / "hopper-expert-v2_25.npz",
    "walker2d": _ROOT / "d4rl" / "walker2d-expert-v2_20.npz",
}


def paper_data_path(task: str) -> Path:
    """The paper's own demonstration file for ``task`` (D4RL expert prefixes); a ConfigError if there is none."""
    if task not in PAPER_DATA:
        raise ConfigError(
            f"data.source=d4rl_paper: the paper's data ship for {', '.join(sorted(PAPER_DATA))} only, not '{task}'"
        )
    return PAPER_DATA[task]
