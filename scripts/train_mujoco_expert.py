"""Train a SAC expert for a MuJoCo task with TorchRL, resumably; keep the best actor as a committed weight file.

``python scripts/train_mujoco_expert.py --task hopper [--total-steps 1000000] [--stop-after 50000]``

Every ``--checkpoint-every`` env steps the whole training state (networks, target networks, optimiser,
replay buffer, step counters, RNG) is written atomically to ``--checkpoint-dir``; a killed run started
again with the same arguments continues from there. The same state without the replay buffer (a few MB) is
also written to ``--portable-dir``, small enough to commit: on a machine that has only that, training resumes
from it and refills the buffer with the current policy (``--random-steps`` transitions) before updating again.
Every ``--eval-every`` steps the deterministic policy
runs 10 seeded episodes (seeds 10_000+, disjoint from every seed the CCIL experiments use); the best actor so
far is saved to ``ccil_rl/experts/weights/<task>_sac.pt`` with its return and step count beside it.
"""
from __future__ import annotations

import argparse
import logging
import shutil
import sys
import time
from pathlib import Path

import torch
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, ReplayBuffer
from torchrl.envs.utils import ExplorationType
from torchrl.objectives import SACLoss, SoftUpdate

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from ccil_rl.artifacts import save_tensors, write_json  # noqa: E402
from ccil_rl.envs.mujoco import DIMS, EPISODE_STEPS, GYM_IDS, make_mujoco_env  # noqa: E402
from ccil_rl.evaluation import evaluate_policy  # noqa: E402
from ccil_rl.experts.sac import (deterministic_expert, expert_weights_path, make_qvalue,  # noqa: E402
                                 make_sac_actor)
from ccil_rl.training import flush_denormals  # noqa: E402

logging.getLogger("torchrl").setLevel(logging.WARNING)

EVAL_SEED = 10_000
EVAL_EPISODES = 10


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", required=True, choices=sorted(GYM_IDS))
    parser.add_argument("--total-steps", type=int, default=1_000_000)
    parser.add_argument("--stop-after", type=int, default=None, help="env steps to run in this invocation")
    parser.add_argument("--random-steps", type=int, default=5_000)
    parser.add_argument("--frames-per-batch", type=int, default=1_000)
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--buffer-size", type=int, default=1_000_000)
    parser.add_argument("--hidden", type=int, nargs="+", default=[256, 256])
    parser.add_argument("--lr", type=float, default=3e-4)
    parser.add_argument("--gamma", type=float, default=0.99)
    parser.add_argument("--tau", type=float, default=0.005)
    parser.add_argument("--checkpoint-every", type=int, default=10_000)
    parser.add_argument("--eval-every", type=int, default=20_000)
    parser.add_argument("--checkpoint-dir", type=Path, default=None, help="default: checkpoints/sac_<task>")
    parser.add_argument("--portable-dir", type=Path, default=None,
                        help="default: results/experts/sac_training (the buffer-less state, <task>.pt)")
    parser.add_argument("--weights-dir", type=Path, default=None, help="default: ccil_rl/experts/weights")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1)
    return parser.parse_args()


def save_checkpoint(directory: Path, state: dict, buffer: ReplayBuffer) -> None:
    """Write state and buffer to a fresh folder, then swap it in, so a kill never leaves half a checkpoint."""
    staging = directory.with_name(directory.name + ".staging")
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir(parents=True)
    torch.save(state, staging / "state.pt")
    buffer.dumps(staging / "buffer")
    old = directory.with_name(directory.name + ".old")
    shutil.rmtree(old, ignore_errors=True)
    if directory.exists():
        directory.rename(old)
    staging.rename(directory)
    shutil.rmtree(old, ignore_errors=True)


def save_best(path: Path, actor_net: torch.nn.Module, info: dict) -> None:
    save_tensors(path, actor_net.state_dict())
    write_json(path.with_suffix(".json"), info)


def main() -> None:
    args = parse_args()
    torch.set_num_threads(args.threads)
    flush_denormals()
    ckpt_dir = args.checkpoint_dir or Path("checkpoints") / f"sac_{args.task}"
    portable = (args.portable_dir or Path("results") / "experts" / "sac_training") / f"{args.task}.pt"
    obs_dim, action_dim = DIMS[args.task]

    actor = make_sac_actor(obs_dim, action_dim, args.hidden)
    qvalue = make_qvalue(obs_dim, action_dim, args.hidden)
    with torch.no_grad():
        probe = make_mujoco_env(args.task, 1, args.seed).reset()
        actor(probe), qvalue(actor(probe))
    loss = SACLoss(actor, qvalue, num_qvalue_nets=2, loss_function="l2", delay_qvalue=True,
                   target_entropy=-float(action_dim))
    loss.make_value_estimator(gamma=args.gamma)
    target_updater = SoftUpdate(loss, tau=args.tau)
    optimizer = torch.optim.Adam(loss.parameters(), lr=args.lr)
    buffer = ReplayBuffer(storage=LazyTensorStorage(args.buffer_size), batch_size=args.batch_size)

    frames, updates, best, history = 0, 0, -float("inf"), []
    full = (ckpt_dir / "state.pt").exists()
    if full or portable.exists():
        state = torch.load(ckpt_dir / "state.pt" if full else portable, weights_only=True)
        loss.load_state_dict(state["loss"])
        optimizer.load_state_dict(state["optimizer"])
        if full:
            buffer.loads(ckpt_dir / "buffer")
        frames, updates, best, history = state["frames"], state["updates"], state["best"], state["history"]
        torch.set_rng_state(state["torch_rng"])
        source = f"({len(buffer)} transitions)" if full else f"from {portable}, without its replay buffer"
        print(f"resumed at {frames} env steps {source}", flush=True)
    else:
        torch.manual_seed(args.seed)
    if frames >= args.total_steps:
        print(f"already trained for {frames} steps", flush=True)
        return

    stop_at = min(args.total_steps, frames + args.stop_after) if args.stop_after else args.total_steps
    collector = Collector(
        lambda: make_mujoco_env(args.task, 1, args.seed + frames),
        actor,
        frames_per_batch=args.frames_per_batch,
        total_frames=stop_at - frames,
        init_random_frames=max(args.random_steps - frames, 0),
        exploration_type=ExplorationType.RANDOM,
    )
    started, frames_at_start = time.time(), frames
    for batch in collector:
        buffer.extend(batch.reshape(-1).cpu())
        frames += batch.numel()
        if len(buffer) >= args.random_steps:  # the first random steps, or a buffer refilled after a portable resume
            for _ in range(batch.numel()):
                losses = loss(buffer.sample())
                total = losses["loss_actor"] + losses["loss_qvalue"] + losses["loss_alpha"]
                optimizer.zero_grad()
                total.backward()
                optimizer.step()
                target_updater.step()
                updates += 1
            collector.update_policy_weights_()
        if frames % args.eval_every < batch.numel():
            expert = deterministic_expert(actor.module[0].module)
            result = evaluate_policy(lambda n, s: make_mujoco_env(args.task, n, s), expert,
                                     episodes=EVAL_EPISODES, max_steps=EPISODE_STEPS, seed=EVAL_SEED)
            history.append({"frames": frames, "return_mean": result["return_mean"]})
            rate = (frames - frames_at_start) / max(time.time() - started, 1e-9)
            print(f"{args.task}: {frames} steps, eval return {result['return_mean']:.1f} "
                  f"± {result['return_std']:.1f} (best {max(best, result['return_mean']):.1f}), "
                  f"{rate:.1f} steps/s this run", flush=True)
            if result["return_mean"] > best:
                best = result["return_mean"]
                weights = (args.weights_dir / expert_weights_path(args.task).name if args.weights_dir
                           else expert_weights_path(args.task))
                save_best(weights, actor.module[0].module, {
                    "task": args.task, "gym_id": GYM_IDS[args.task], "obs_dim": obs_dim, "action_dim": action_dim,
                    "hidden": args.hidden, "env_steps": frames, "updates": updates,
                    "eval_seed": EVAL_SEED, "eval_episodes": EVAL_EPISODES,
                    "return_mean": result["return_mean"], "return_std": result["return_std"],
                    "returns": result["returns"], "algorithm": "SAC (torchrl SACLoss, 2 Q-nets, auto entropy)",
                    "torch": torch.__version__,
                })
        if frames % args.checkpoint_every < batch.numel() or frames >= stop_at:
            state = {
                "loss": loss.state_dict(), "optimizer": optimizer.state_dict(), "frames": frames,
                "updates": updates, "best": best, "history": history, "torch_rng": torch.get_rng_state(),
                "args": {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()},
            }
            save_checkpoint(ckpt_dir, state, buffer)
            save_tensors(portable, state)  # the same state without the buffer
    collector.shutdown()
    print(f"stopped at {frames} env steps, best eval return {best:.1f}", flush=True)


if __name__ == "__main__":
    main()
