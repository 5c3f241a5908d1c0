"""The drone tasks (the authors' gym-pybullet-drones fork): hover, circle and fly through a gate.

Success: the episode runs its 20 s without touching the gate, and both the mean tracking error
``‖target − position‖`` over the episode and the final one are below the task's tolerance (5 cm for
hover, 10 cm for circle and fly-through); the fly-through drone must also cross y = −1 inside the gate's
opening. Success reads the env's clean ``state`` and ``target``, so observation noise never changes it.

Demonstrations are executed with the release's 0.1 RPM Gaussian noise on the applied RPMs and labelled with
the expert's clean command (the expert's ``applied_action``, see :mod:`ccil_rl.experts.drone`). An episode whose
mean squared tracking error exceeds 10 m² counts as diverged (:mod:`ccil_rl.bounded_scores`).
"""
from __future__ import annotations

from functools import partial

import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase

from ccil_rl.envs import drone
from ccil_rl.envs.blocks import replayed_blocks
from ccil_rl.experts.drone import RELEASE_ACTUATION_NOISE_RPM, make_drone_expert
from ccil_rl.task_spec import TaskSpec

# an episode diverged when its mean squared tracking error exceeds 10 m² (the reward is −‖target − position‖² per
# step): a root-mean-square distance above 3.2 m, farther than any target of the three courses (within 1.9 m of the
# start) ever is, so the drone has flown off, not merely failed to follow
DIVERGENCE_REWARD = -10.0
GATE_OPENING_HALF_WIDTH = 0.275
GATE_OPENING_TOP = 0.525


def _first_done_index(done: torch.Tensor) -> torch.Tensor:
    """Index of each row's first done step (the last step when none is done)."""
    steps = torch.arange(done.shape[-1], device=done.device).expand_as(done)
    return torch.where(done, steps, done.shape[-1] - 1).amin(-1)


def _passed_gate(position: torch.Tensor, alive: torch.Tensor) -> torch.Tensor:
    crossed = (position[..., 1] < drone.GATE_Y) & alive
    index = torch.where(crossed.any(-1), crossed.int().argmax(-1), 0)
    at_gate = position.gather(-2, index.view(-1, 1, 1).expand(-1, 1, 3)).squeeze(-2)
    inside = (at_gate[..., 0].abs() < GATE_OPENING_HALF_WIDTH) & (at_gate[..., 2] < GATE_OPENING_TOP)
    return crossed.any(-1) & inside


def tracking_success(rollout: TensorDictBase, *, tolerance: float, gate: bool) -> torch.Tensor:
    """``[B, T]`` rollout -> ``[B]`` success (see the module doc); steps after an episode's first done are ignored."""
    position = rollout.get(("next", "state"))[..., drone.POS]
    error = (rollout.get(("next", "target")) - position).norm(dim=-1)
    done = rollout.get(("next", "done")).squeeze(-1)
    last = _first_done_index(done)
    alive = torch.arange(done.shape[-1], device=done.device) <= last.unsqueeze(-1)
    mean_error = (error * alive).sum(-1) / alive.sum(-1)
    final_error = error.gather(-1, last.unsqueeze(-1)).squeeze(-1)
    collided = rollout.get(("next", "terminated")).squeeze(-1).gather(-1, last.unsqueeze(-1)).squeeze(-1)
    success = (mean_error < tolerance) & (final_error < tolerance) & ~collided
    if gate:
        success &= _passed_gate(position, alive)
    return success


def _drone_task(name: str, course: str, tolerance: float, num_demos: int, description: str,
                observe_progress: bool = True, actuation_noise_rpm: float = RELEASE_ACTUATION_NOISE_RPM) -> TaskSpec:
    def make_env(num_envs: int = 1, seed: int = 0) -> EnvBase:
        return drone.make_drone_env(course, num_envs, seed, observe_progress=observe_progress)

    return TaskSpec(
        name=name,
        make_env=make_env,
        make_blocked_env=replayed_blocks(make_env),
        make_expert=partial(make_drone_expert, actuation_noise_rpm),
        num_demos=num_demos,
        horizon=drone.EPISODE_STEPS,
        obs_dim=drone.OBS_DIM if observe_progress else drone.OBS_DIM_WITHOUT_PROGRESS,
        action_dim=drone.ACTION_DIM,
        action_low=-torch.ones(drone.ACTION_DIM),
        action_high=torch.ones(drone.ACTION_DIM),
        success_fn=partial(tracking_success, tolerance=tolerance, gate=drone.COURSES[course].gate),
        true_dynamics=drone.drone_step if observe_progress else drone.drone_step_without_progress,
        kick_velocity=(10, 11, 12),  # linear velocity
        divergence_reward=DIVERGENCE_REWARD,
        description=description + ("" if observe_progress else "; the observation leaves out the episode progress "
                                   "τ (20 values, as in the release)")
        + ("" if actuation_noise_rpm == RELEASE_ACTUATION_NOISE_RPM else
           f"; demonstrations executed with {actuation_noise_rpm:g} RPM actuation noise"),
    )


# name: (course, success tolerance in m, the release's demonstration count, description)
_COURSES = {
    "drone_hover": ("hover", 0.05, 5, "Crazyflie hover at (0, 0, 0.7) reached along a straight line"),
    "drone_circle": ("circle", 0.1, 50, "Crazyflie tracing a circle of radius 0.3 m"),
    "drone_flythrough": ("flythrough", 0.1, 50, "Crazyflie flying to (0, -1.8, 0.45) through a gate at y = -1"),
}
TASKS: dict[str, TaskSpec] = {name: _drone_task(name, *course) for name, course in _COURSES.items()}


def drone_variant(name: str, *, observe_progress: bool = True, actuation_noise_rpm: float | None = None) -> TaskSpec:
    """Drone task ``name`` with the release's 20-value observation where ``observe_progress`` is False (the episode
    progress τ left out, so a policy cannot play a schedule from the clock: ``task.observe_progress=false``), and
    its expert executing with ``actuation_noise_rpm`` of Gaussian RPM noise instead of the release's 0.1
    (``task.actuation_noise_rpm``: demonstrations that stray further, labelled with the expert's clean command)."""
    noise = RELEASE_ACTUATION_NOISE_RPM if actuation_noise_rpm is None else float(actuation_noise_rpm)
    return _drone_task(name, *_COURSES[name], observe_progress=observe_progress, actuation_noise_rpm=noise)
