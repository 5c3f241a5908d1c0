"""The episode_tails diagnostic: pooled medians and tail shares on hand-made seed records, and the command line."""
from __future__ import annotations

import json
import subprocess
import sys

from ccil_rl.diagnose import episode_tails

COMMAND = [sys.executable, "-m", "ccil_rl.diagnose", "episode_tails"]


def records() -> list[dict]:
    return [{"expert": {"returns": [-1.0, -1.0]}, "methods": {"bc": {"returns": [-10.0, -1e6]}, "ccil": {"returns": [-9.0, -8.0]}}},
            {"expert": {"returns": [-2.0, -1.0]}, "methods": {"bc": {"returns": [-11.0, -12.0]}, "ccil": {"returns": [-7.0, -1e7]}}}]


def test_pooled_median_and_the_share_below_the_threshold():
    figures = episode_tails.tails(records(), below=-1e5)
    assert set(figures) == {"expert", "bc", "ccil"}  # no NoiseBC evaluated
    assert figures["bc"] == {"episodes": 4, "median": -11.5, "below_fraction": 0.25, "seeds_with_any": 1, "seeds": 2}
    assert figures["ccil"]["median"] == -8.5 and figures["ccil"]["below_fraction"] == 0.25
    assert figures["expert"]["below_fraction"] == 0.0 and figures["expert"]["median"] == -1.0


def test_the_command_prints_a_row_per_method_and_refuses_an_empty_directory(tmp_path):
    raw = tmp_path / "raw"
    raw.mkdir()
    for i, record in enumerate(records()):
        (raw / f"seed{i}.json").write_text(json.dumps(record))
    proc = subprocess.run([*COMMAND, str(raw), "--below=-1e5"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert f"| {raw} | bc | 4 | -11.5 | 25.0% | 1/2 |" in proc.stdout.splitlines()
    empty = subprocess.run([*COMMAND, str(tmp_path), "--below=0"], capture_output=True, text=True)
    assert empty.returncode != 0 and empty.stdout == "" and empty.stderr.strip() == f"error: no seed<N>.json in {tmp_path}"
