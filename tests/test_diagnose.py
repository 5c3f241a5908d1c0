"""python -m ccil_rl.diagnose: the dispatcher lists every registered kind, runs one, and refuses an unknown one."""
from __future__ import annotations

import argparse
import subprocess
import sys

import pytest

from ccil_rl.diagnose import KINDS, kind_module
from ccil_rl.diagnose.__main__ import main, summary

COMMAND = [sys.executable, "-m", "ccil_rl.diagnose"]


def test_help_lists_every_registered_kind_with_its_summary():
    proc = subprocess.run([*COMMAND, "--help"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    listed = [line.split()[0] for line in proc.stdout.split("kinds:\n", 1)[1].splitlines()]
    assert listed == list(KINDS)
    for kind in KINDS:
        assert f"{kind}  " in proc.stdout and summary(kind) in proc.stdout


def test_an_unknown_kind_is_a_one_line_error_naming_the_known_ones():
    proc = subprocess.run([*COMMAND, "label_rech", "runs/x"], capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.splitlines() == [f"error: unknown kind 'label_rech'; the kinds are {', '.join(KINDS)}"]


def test_no_kind_prints_the_list_as_an_error(capsys):
    assert main([]) == 2
    assert "kinds:" in capsys.readouterr().err


@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_declares_its_options_and_a_summary(kind):
    module = kind_module(kind)
    assert summary(kind) and callable(module.main)
    parser = argparse.ArgumentParser(prog=f"python -m ccil_rl.diagnose {kind}")
    module.add_arguments(parser)
    assert parser.format_help().startswith(f"usage: python -m ccil_rl.diagnose {kind}")


def test_a_kind_help_shows_its_own_options(capsys):
    with pytest.raises(SystemExit) as done:
        main(["label_reach", "--help"])
    assert done.value.code == 0
    shown = capsys.readouterr().out
    assert shown.startswith("usage: python -m ccil_rl.diagnose label_reach") and "--states" in shown and "--show" in shown
