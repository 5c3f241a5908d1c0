"""Learning curves of a run from its CSV logs: ``python -m ccil_rl.curves RUN_DIR`` -> ``RUN_DIR/curves.png``.

One panel per logged quantity (dynamics loss and MSE, BC loss, validation return of the policies), one line per
seed and stage, against optimiser steps. Reads ``RUN_DIR/logs/seed<N>_<stage>/scalars/*.csv`` (TorchRL's CSV
logger: ``index,value`` rows; ``optim_steps.csv`` maps an index to the optimiser step count).
"""
from __future__ import annotations

import argparse
import sys
from collections import defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

PANELS = ("loss_dynamics", "mse", "loss_bc", "validation_return")
COLOURS = {"dynamics": "C0", "bc": "C1", "noisebc": "C2", "ccil": "C3"}


def read_scalar(path: Path) -> dict[int, float]:
    rows = (line.split(",") for line in path.read_text().splitlines() if line.strip())
    return {int(float(i)): float(v) for i, v in rows}


def collect_curves(run_dir: Path) -> dict[str, dict[str, tuple[list[float], list[float]]]]:
    """``{quantity: {"seed<N>_<stage>": (optimiser steps, values)}}`` of every logged run in ``run_dir``."""
    curves: dict[str, dict] = defaultdict(dict)
    for scalars in sorted((run_dir / "logs").glob("*/scalars")):
        steps_file = scalars / "optim_steps.csv"
        steps = read_scalar(steps_file) if steps_file.exists() else {}
        for name in PANELS:
            path = scalars / f"{name}.csv"
            if path.exists():
                values = read_scalar(path)
                xs = [steps.get(i, float(i)) for i in values]
                curves[name][scalars.parent.name] = (xs, list(values.values()))
    return curves


def plot_curves(run_dir: str | Path) -> Path:
    """Draw every logged curve of ``run_dir`` to ``run_dir/curves.png``; a ValueError if there are none."""
    run_dir = Path(run_dir)
    curves = collect_curves(run_dir)
    if not curves:
        raise ValueError(f"no CSV learning curves under {run_dir / 'logs'} (was logger.backend=csv?)")
    names = [n for n in PANELS if n in curves]
    fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.2), squeeze=False)
    for ax, name in zip(axes[0], names):
        labelled = set()
        for label, (xs, ys) in sorted(curves[name].items()):
            stage = label.split("_", 1)[1]
            ax.plot(xs, ys, color=COLOURS.get(stage, "C4"), alpha=0.6, linewidth=1,
                    label=None if stage in labelled else stage)
            labelled.add(stage)
        ax.set_title(name)
        ax.set_xlabel("optimiser steps")
        if name.startswith("loss") or name == "mse":
            ax.set_yscale("log")
        ax.legend(fontsize=7)
    fig.tight_layout()
    out = run_dir / "curves.png"
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    args = parser.parse_args(argv)
    try:
        print(f"wrote {plot_curves(args.run_dir)}")
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
