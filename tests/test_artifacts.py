"""Artefacts on disk: a large cached file linked rather than copied, and left alone where it cannot be."""
from __future__ import annotations

import os

from ccil_rl.artifacts import hard_link


def test_hard_link_replaces_the_target_with_a_second_name_of_the_source(tmp_path):
    source, target = tmp_path / "cache.npz", tmp_path / "run" / "demos.npz"
    source.write_bytes(b"collected")
    target.parent.mkdir()
    target.write_bytes(b"older")
    assert hard_link(source, target)
    assert os.path.samefile(source, target)
    assert sorted(p.name for p in target.parent.iterdir()) == ["demos.npz"]  # no temporary name left behind


def test_hard_link_reports_failure_and_leaves_the_target_as_it_was(tmp_path):
    target = tmp_path / "demos.npz"
    target.write_bytes(b"older")
    assert not hard_link(tmp_path / "missing.npz", target)
    assert target.read_bytes() == b"older"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demos.npz"]
