"""Evaluation throughput (env steps per second, policy included) against raw simulator stepping.

Pendulum: ``evaluate_policy`` (TorchRL env, batched BC policy, reward and step counting) on one batch of
pendulums, against the bare one-step map on the same batch (no policy, no TorchRL).

Hopper: ``evaluate_policy`` on ``--hopper-envs`` v5 Hoppers (one ``SyncVectorEnv``, one batched policy call per
step, auto-reset after falls) against a single raw gymnasium ``Hopper-v5`` stepped with random actions and
reset when it falls (no policy, no TorchRL). ``hopper_gym_vector`` separates what the simulator costs when
``--hopper-envs`` of them are stepped together: gymnasium's own ``SyncVectorEnv`` of that many Hoppers with
random actions (no policy, no TorchRL) against the same single raw env.

Robustness sweep (``sweep_<task>``): the perturbation sweep of a seed's three policies (the protocol's levels,
``robustness.episodes`` episodes each) as the robustness stage runs it, every method and level a block of one
blocked env (:mod:`ccil_rl.blocked_evaluation`), against one ``evaluate_policy`` env per method and level as
it ran before; ``same_figures`` says whether the two gave the same figures. Episodes are cut to
``--sweep-steps`` steps (the kick comes halfway) on pendulum_cont, drone_hover and hopper.

``python benchmarks/evaluation.py [--envs 100000] [--steps 500] [--hopper-envs 100] [--hopper-steps 300]
[--sweep-steps 500 300 100]``
"""
from __future__ import annotations

import argparse
import sys
import time
from functools import partial
from pathlib import Path

import torch
from omegaconf import OmegaConf

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import best_time, case, emit  # noqa: E402

from ccil_rl.config import RobustnessConfig  # noqa: E402
from ccil_rl.envs.pendulum import pendulum_step  # noqa: E402
from ccil_rl.evaluation import evaluate_policy  # noqa: E402
from ccil_rl.modules.policy import make_bc_policy  # noqa: E402
from ccil_rl.robustness import perturbation_sweep, sweep_conditions  # noqa: E402
from ccil_rl.run.robustness import perturbation_sweeps  # noqa: E402
from ccil_rl.run.stages import episode_steps  # noqa: E402
from ccil_rl.tasks import get_task  # noqa: E402
from ccil_rl.transforms import StateKick  # noqa: E402

SWEEP_TASKS = ("pendulum_cont", "drone_hover", "hopper")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=100_000)
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--hopper-envs", type=int, default=100)  # the evaluation protocol's episode count
    parser.add_argument("--hopper-steps", type=int, default=1000)  # one full episode
    parser.add_argument("--sweep-steps", type=int, nargs=len(SWEEP_TASKS), default=[500, 300, 100],
                        help="episode steps of the sweep on " + ", ".join(SWEEP_TASKS))
    args = parser.parse_args()
    task = get_task("pendulum_cont")
    policy = make_bc_policy(3, 1, task.action_low, task.action_high)
    n, t = args.envs, args.steps

    def ours():
        evaluate_policy(task.make_env, policy, episodes=n, max_steps=t, seed=0, success_fn=task.success_fn)

    state = torch.rand(n, 3)
    torque = torch.zeros(n, 1)

    @torch.no_grad()
    def raw():
        s = state
        for _ in range(t):
            s = pendulum_step(s, torque)

    ours_rate = n * t / best_time(ours, repeats=2)
    raw_rate = n * t / best_time(raw, repeats=2)
    hopper_ours, hopper_raw, hopper_vector = hopper_rates(args.hopper_envs, args.hopper_steps)
    sweeps = [sweep_case(name, steps) for name, steps in zip(SWEEP_TASKS, args.sweep_steps)]
    emit("evaluation", [case("pendulum", ours_rate, raw_rate, "env steps/s", higher_is_better=True),
                        case("hopper", hopper_ours, hopper_raw, "env steps/s", higher_is_better=True),
                        case("hopper_gym_vector", hopper_vector, hopper_raw, "env steps/s", higher_is_better=True),
                        *sweeps],
         envs=n, steps=t, hopper_envs=args.hopper_envs, hopper_steps=args.hopper_steps,
         sweep_steps=dict(zip(SWEEP_TASKS, args.sweep_steps)),
         target="pendulum ≥ 1,000,000 env steps/s with the policy; hopper ≥ 0.8× one raw env.step loop; "
                "each sweep blocked faster than separate, with the same figures")


def sweep_case(name: str, steps: int) -> dict:
    """The robustness sweep of three release-architecture policies on ``name``: blocked against one env per level."""
    task = get_task(name)
    cfg = OmegaConf.create({"robustness": OmegaConf.structured(RobustnessConfig), "budget": {"max_episode_steps": steps}})
    levels = {"observation": list(cfg.robustness.levels), "action": list(cfg.robustness.levels)}
    if task.kick_velocity is not None:
        levels["kick"] = list(cfg.robustness.kick_levels)
    torch.manual_seed(0)
    policies = {m: make_bc_policy(task.obs_dim, task.action_dim, task.action_low, task.action_high,
                                  hidden=(256, 256), tanh_output=True) for m in ("bc", "noisebc", "ccil")}
    env_steps = len(policies) * len(sweep_conditions(levels)) * cfg.robustness.episodes * episode_steps(cfg, task)
    start = time.perf_counter()
    blocked = perturbation_sweeps(cfg, task, policies, 0, levels)
    blocked_s = time.perf_counter() - start
    start = time.perf_counter()
    separate = {m: perturbation_sweep(partial(separate_return, cfg, task, p, 0), levels) for m, p in policies.items()}
    separate_s = time.perf_counter() - start
    return {**case(f"sweep_{name}", env_steps / blocked_s, env_steps / separate_s, "env steps/s", higher_is_better=True),
            "same_figures": blocked == separate}


def separate_return(cfg, task, policy, seed: int, kind: str, size: float) -> dict:
    """One level of the sweep in its own env, as the robustness stage evaluated it before blocks."""
    steps = episode_steps(cfg, task)
    kick = (StateKick(size, max(1, steps // 2), task.kick_velocity, seed=seed),) if kind == "kick" else ()
    return evaluate_policy(task.make_env, policy, episodes=cfg.robustness.episodes, max_steps=steps, seed=seed,
                           success_fn=task.success_fn, observation_noise=size if kind == "observation" else 0.0,
                           action_noise=size if kind == "action" else 0.0, transforms=kick)


def hopper_rates(envs: int, steps: int) -> tuple[float, float, float]:
    """(batched evaluation with a 64x64 BC policy, raw single-env gymnasium stepping, gymnasium's vector env
    of ``envs`` Hoppers) in env steps/s."""
    import gymnasium as gym
    import numpy as np

    task = get_task("hopper")
    policy = make_bc_policy(task.obs_dim, task.action_dim, task.action_low, task.action_high)

    def ours():
        evaluate_policy(task.make_env, policy, episodes=envs, max_steps=steps, seed=0)

    env = gym.make("Hopper-v5")
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(envs * steps, 3)).astype(np.float32)

    def raw():
        env.reset(seed=0)
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()

    vector = gym.vector.SyncVectorEnv([lambda: gym.make("Hopper-v5") for _ in range(envs)],
                                      autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    batched_actions = actions.reshape(steps, envs, 3)

    def raw_vector():
        vector.reset(seed=0)
        for a in batched_actions:
            vector.step(a)

    total = envs * steps
    return (total / best_time(ours, repeats=2), total / best_time(raw, repeats=2),
            total / best_time(raw_vector, repeats=2))


if __name__ == "__main__":
    main()
