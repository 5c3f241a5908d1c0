"""Rollout animations: the pendulum drawer, the video=true switch, a clear error where a task has none."""
from __future__ import annotations

import pytest
import torch
from hydra import compose, initialize_config_dir
from PIL import Image

from ccil_rl.config import register_configs
from ccil_rl.errors import ConfigError
from ccil_rl.run import run
from ccil_rl.video import animate_pendulum

from conftest import REPO_ROOT


def cfg_with(*overrides: str):
    register_configs()
    with initialize_config_dir(config_dir=str(REPO_ROOT / "conf"), version_base="1.3"):
        return compose("config", overrides=["budget=smoke", "seeds=[0]", "progress=false", "logger.backend=none",
                                            "budget.eval_episodes=2", *overrides])


def test_pendulum_animation_has_one_frame_per_drawn_step(tmp_path):
    theta = torch.linspace(0, 3.0, 50)
    obs = torch.stack([theta.sin(), theta.cos(), torch.zeros(50)], -1)
    path = animate_pendulum(obs, tmp_path / "p.gif", every=5)
    assert Image.open(path).n_frames == 10


def test_video_switch_writes_one_animation_per_method(tmp_path):
    run(cfg_with("video=true", "methods=[bc,ccil]"), tmp_path)
    assert sorted(p.name for p in (tmp_path / "videos").iterdir()) == ["seed0_bc.gif", "seed0_ccil.gif"]


def test_video_for_a_task_without_animation_is_a_one_line_error(tmp_path):
    with pytest.raises(ConfigError, match="video: no animation for task 'hopper'.*pendulum_cont"):
        run(cfg_with("task=hopper", "data=d4rl_paper", "video=true"), tmp_path)
    assert not (tmp_path / "results.json").exists()
