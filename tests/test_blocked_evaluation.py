"""Blocked evaluation: every block of one env gives the figures of its own ``evaluate_policy`` call, bit for bit."""
from __future__ import annotations

import pytest
import torch
from omegaconf import OmegaConf

import ccil_rl.blocked_evaluation as blocked
from ccil_rl.blocked_evaluation import Block, evaluate_blocks
from ccil_rl.evaluation import evaluate_policy
from ccil_rl.modules.policy import make_bc_policy
from ccil_rl.robustness import perturbation_sweep
from ccil_rl.run.robustness import perturbation_sweeps
from ccil_rl.run.stages import evaluate, evaluate_methods
from ccil_rl.tasks import get_task
from ccil_rl.transforms import StateKick


def _policies(task, count: int = 2):
    torch.manual_seed(0)
    return [make_bc_policy(task.obs_dim, task.action_dim, task.action_low, task.action_high, hidden=(32, 32))
            for _ in range(count)]


def _blocks(task, steps: int) -> list[Block]:
    """Two policies, each unperturbed, with observation noise, action noise, both, and a kick where the task has one."""
    blocks = []
    for policy in _policies(task):
        blocks += [Block(policy), Block(policy, observation_noise=0.1), Block(policy, action_noise=0.3),
                   Block(policy, observation_noise=0.01, action_noise=0.03)]
        if task.kick_velocity is not None:
            blocks.append(Block(policy, kick=1.0, kick_at_step=steps // 2))
    return blocks


def _apart(task, block: Block, episodes: int, steps: int, seed: int, final_success_fn=None) -> dict:
    """The block's evaluation as the robustness stage made it before blocks: its own env."""
    kick = (StateKick(block.kick, block.kick_at_step, task.kick_velocity, seed=seed),) if block.kick else ()
    return evaluate_policy(task.make_env, block.policy, episodes=episodes, max_steps=steps, seed=seed,
                           success_fn=task.success_fn, final_success_fn=final_success_fn,
                           observation_noise=block.observation_noise, action_noise=block.action_noise,
                           transforms=kick)


# pendulum_disc: the wall's bisection runs on the rows that hit it, a batch whose size the other blocks change;
# drone_flythrough, f1tenth and hopper end episodes early, so blocks reset apart (and redraw their noise) mid-rollout.
# f1tenth's single-track model is a matrix product, which MKL rounds differently for 1-3 rows than for more: its
# blocks of 3 episodes differ from their own envs by rounding errors, from 4 on they do not.
CASES = [("pendulum_cont", 120, 5), ("pendulum_disc", 120, 5), ("drone_hover", 120, 5), ("drone_flythrough", 120, 5),
         ("f1tenth", 40, 5), ("hopper", 80, 4)]


@pytest.mark.parametrize("task_name,steps,episodes", CASES)
def test_every_block_has_the_figures_of_its_own_evaluation_bit_for_bit(task_name, steps, episodes):
    task = get_task(task_name)
    blocks = _blocks(task, steps)
    together = evaluate_blocks(task, blocks, episodes=episodes, max_steps=steps, seed=7)
    apart = [_apart(task, block, episodes, steps, 7) for block in blocks]
    assert together == apart
    assert len({tuple(f["returns"]) for f in apart}) > len(blocks) // 2  # the blocks are different evaluations


def test_blocks_split_over_several_envs_keep_their_figures(monkeypatch):
    task = get_task("pendulum_cont")
    blocks = _blocks(task, 60)
    whole = evaluate_blocks(task, blocks, episodes=4, max_steps=60, seed=3)
    monkeypatch.setattr(blocked, "ROLLOUT_BYTES", 3 * 4 * 60 * 78)  # three blocks of 78-byte steps per env
    assert evaluate_blocks(task, blocks, episodes=4, max_steps=60, seed=3) == whole


def test_a_task_without_a_blocked_env_evaluates_its_blocks_apart():
    pytest.importorskip("metaworld")
    task = get_task("metaworld_drawer_close")
    assert task.make_blocked_env is None
    blocks = _blocks(task, 20)[:2]
    together = evaluate_blocks(task, blocks, episodes=2, max_steps=20, seed=3, final_success=True)
    assert together == [_apart(task, block, 2, 20, 3, task.final_success_fn) for block in blocks]


def test_the_robustness_sweep_of_every_method_equals_one_evaluation_per_level():
    task = get_task("drone_hover")
    cfg = OmegaConf.create({"robustness": {"levels": [0.0, 0.01, 0.1], "kick_levels": [0.0, 1.0], "episodes": 3},
                            "budget": {"max_episode_steps": 60}})
    levels = {"observation": [0.0, 0.01, 0.1], "action": [0.0, 0.01, 0.1], "kick": [0.0, 1.0]}
    policies = dict(zip(["bc", "ccil"], _policies(task)))

    def one_evaluation(policy, kind, size):
        block = Block(policy, kick=size, kick_at_step=30) if kind == "kick" else Block(
            policy, observation_noise=size if kind == "observation" else 0.0, action_noise=size if kind == "action" else 0.0)
        return _apart(task, block, 3, 60, 11)

    expected = {m: perturbation_sweep(lambda kind, size: one_evaluation(p, kind, size), levels) for m, p in policies.items()}
    assert perturbation_sweeps(cfg, task, policies, 11, levels) == expected


def test_the_evaluation_stage_of_every_method_equals_one_evaluation_each():
    task = get_task("pendulum_cont")
    cfg = OmegaConf.create({"budget": {"eval_episodes": 6, "max_episode_steps": 80},
                            "eval": {"observation_noise": 0.01, "action_noise": 0.01}})
    policies = dict(zip(["bc", "noisebc", "ccil"], _policies(task, 3)))
    assert evaluate_methods(cfg, task, policies, 5) == {m: evaluate(cfg, task, p, 5) for m, p in policies.items()}
