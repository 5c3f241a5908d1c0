"""The README's commands and example stay true."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _bash_blocks() -> list[str]:
    return [b.strip() for b in re.findall(r"```bash\n(.*?)```", README, re.S)]


def test_readme_has_exactly_two_fresh_machine_commands():
    section = README.split("## Two commands for a fresh machine", 1)[1].split("\n## ", 1)[0]
    blocks = [b.strip() for b in re.findall(r"```bash\n(.*?)```", section, re.S)]
    assert len(blocks) == 2
    main_job, tests = blocks
    assert "torch==2.13.0" in main_job and main_job.endswith("python -m ccil_rl")
    assert "torch==2.13.0" in tests and tests.endswith("python -m pytest -q")


def test_ci_runs_the_readme_test_command():
    section = README.split("## Two commands for a fresh machine", 1)[1].split("\n## ", 1)[0]
    test_command = [b.strip() for b in re.findall(r"```bash\n(.*?)```", section, re.S)][1]
    ci = (ROOT / ".ci" / "run").read_text()
    assert test_command in ci.splitlines()
    assert '"$rc" -eq 5' in ci  # no tests collected must fail


def test_readme_cli_examples_use_known_config_groups():
    groups = {p.name for p in (ROOT / "conf").iterdir() if p.is_dir()}
    for block in _bash_blocks():
        for line in block.splitlines():
            if "python -m ccil_rl" not in line:
                continue
            for token in line.split("python -m ccil_rl", 1)[1].split("#")[0].split():
                key, _, value = token.partition("=")
                if "." not in key and (key in groups or key == "hydra/launcher"):
                    for choice in value.split(","):  # a multirun sweeps over comma-separated choices
                        assert (ROOT / "conf" / key / f"{choice}.yaml").exists(), token


@pytest.mark.slow
def test_readme_python_example_runs():
    block = re.findall(r"```python\n(.*?)```", README, re.S)[0]
    exec(compile(block, "README example", "exec"), {})
