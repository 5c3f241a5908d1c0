"""Every bad input of the catalogue stops the run with one line naming the field; docs/errors.md is current."""
from __future__ import annotations

import re
import sys

import pytest

from bad_input_runner import run_case
from bad_inputs import CASES
from conftest import REPO_ROOT


@pytest.mark.parametrize("name", list(CASES))
def test_bad_input_is_one_line_naming_the_field(name, tmp_path):
    _, build, field = CASES[name]
    message = run_case(build(tmp_path), tmp_path)
    assert message, f"{name}: the run did not fail"
    assert "\n" not in message
    assert field in message, message
    assert not (tmp_path / "run" / "results.json").exists()


def test_error_table_lists_every_case_with_its_real_message():
    sys.path.insert(0, str(REPO_ROOT / "scripts"))
    from error_table import table

    documented = (REPO_ROOT / "docs" / "errors.md").read_text()
    assert documented == table(), "docs/errors.md is stale: run python scripts/error_table.py"
    names = re.findall(r"^\| `([a-z0-9_]+)` \|", documented, re.M)
    assert names == list(CASES)
