"""MuJoCo oracle rows per second: the batched ``MujocoOracle`` against the one-row gymnasium oracle it replaced.

Both compute ``(obs, action) -> next_obs`` on the same 20,000 Hopper rows of the paper's D4RL data (rows with a
velocity at the clip are NaN in both and not stepped). The reference sets a gymnasium env to each row and calls
``env.step``, one row at a time on one env, as the oracle did before batching. ``oracle_vs_rollout_alone``
bounds the batched case: its rate against ``mujoco.rollout`` alone on the same prepared states (ratio ≈ 1 means
the physics is the cost). One thread; the three are timed in interleaved rounds, the best of each kept.

``python benchmarks/oracle.py [--rows 20000] [--rounds 3]``
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import mujoco
import mujoco.rollout
import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import best_time, case, emit  # noqa: E402

from ccil_rl.data.demos import load_demonstrations  # noqa: E402
from ccil_rl.datasets import paper_data_path  # noqa: E402
from ccil_rl.envs.mujoco import MujocoOracle, make_gym_env  # noqa: E402


def one_row_oracle(task: str, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """The oracle before batching: ``set_state((0, obs))`` and ``env.step`` per row on one gymnasium env."""
    env = make_gym_env(task).unwrapped
    env.reset(seed=0)
    hidden, nq = env.observation_structure["skipped_qpos"], env.model.nq
    clip = MujocoOracle.VELOCITY_CLIP.get(task)
    obs, act = observation.double().numpy(), action.numpy()
    out = np.empty(obs.shape, dtype=np.float32)
    for i in range(obs.shape[0]):
        qvel = obs[i, nq - hidden:]
        if clip is not None and np.abs(qvel).max() >= clip - 1e-6:
            out[i] = np.nan
            continue
        env.set_state(np.concatenate((np.zeros(hidden), obs[i, :nq - hidden])), qvel)
        out[i] = env.step(act[i])[0]
    return torch.from_numpy(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=20_000)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    demos = load_demonstrations(paper_data_path("hopper"))[:args.rows]
    obs, act = demos["observation"], demos["action"]
    oracle = MujocoOracle("hopper")
    ours, ref = oracle(obs, act), one_row_oracle("hopper", obs, act)
    known = torch.isfinite(ref).all(-1)
    assert torch.equal(known, torch.isfinite(ours).all(-1))
    model, stepped = oracle.model, int(known.sum())
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS.value
    initial = np.zeros((stepped, mujoco.mj_stateSize(model, full)))  # time, qpos, qvel: x = 0, the rest from obs
    initial[:, 1 + oracle.hidden:1 + model.nq + model.nv] = obs[known].double().numpy()
    control = act[known].double().numpy()[:, None, :]
    data = mujoco.MjData(model)
    timed = {"ours": lambda: oracle(obs, act), "reference": lambda: one_row_oracle("hopper", obs, act),
             "rollout": lambda: mujoco.rollout.rollout(model, data, initial, control, nstep=oracle.frame_skip)}
    best = dict.fromkeys(timed, float("inf"))
    for _ in range(args.rounds):  # interleaved, so a busy spell on a shared machine does not favour one side
        for name, fn in timed.items():
            best[name] = min(best[name], best_time(fn, repeats=1))
    rows = obs.shape[0]
    emit("oracle", [
        case("hopper_batched_vs_one_row", rows / best["ours"], rows / best["reference"], "rows/s", higher_is_better=True),
        case("oracle_vs_rollout_alone", stepped / best["ours"], stepped / best["rollout"], "stepped rows/s",
             higher_is_better=True),
    ], rows=rows, stepped_rows=stepped, max_abs_difference=float((ours[known] - ref[known]).abs().max()), threads=1)


if __name__ == "__main__":
    main()
