"""Learning curves from a run's CSV logs."""
from __future__ import annotations

import pytest

from ccil_rl.curves import collect_curves, main, plot_curves


def write_log(run_dir, stage, name, values):
    folder = run_dir / "logs" / stage / "scalars"
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{name}.csv").write_text("".join(f"{i + 1},{v}\n" for i, v in enumerate(values)))
    (folder / "optim_steps.csv").write_text("".join(f"{i + 1},{100.0 * (i + 1)}\n" for i in range(len(values))))


def test_curves_are_read_against_optimiser_steps_and_drawn(tmp_path):
    write_log(tmp_path, "seed0_dynamics", "loss_dynamics", [1.0, 0.5, 0.25])
    write_log(tmp_path, "seed0_bc", "loss_bc", [0.3, 0.1])
    write_log(tmp_path, "seed1_bc", "loss_bc", [0.4, 0.2])
    curves = collect_curves(tmp_path)
    assert curves["loss_dynamics"]["seed0_dynamics"] == ([100.0, 200.0, 300.0], [1.0, 0.5, 0.25])
    assert set(curves["loss_bc"]) == {"seed0_bc", "seed1_bc"}
    assert plot_curves(tmp_path).stat().st_size > 0


def test_a_run_without_logs_is_a_one_line_error(tmp_path, capsys):
    with pytest.raises(ValueError, match="no CSV learning curves"):
        plot_curves(tmp_path)
    assert main([str(tmp_path)]) == 2
    assert capsys.readouterr().err.startswith("error: no CSV learning curves")
