"""Peak memory of making DisturbedAction labels with Newton's method, by how many labels a batch solves.

The implicit solvers hold a ``d × d`` Jacobian a label, so a batch's memory grows with its labels. A batch of
``chunk_size`` transitions (the old rule) solves ``num_draws`` times as many labels; a batch of ``chunk_size``
labels (``CorrectiveLabeler``'s rule) does not. Each case labels the same transitions in a fresh process and
reports its peak resident set (``VmHWM``) against the process's before labelling, and whether its labels equal
the other case's (within 1e-6). The model is an untrained MetaWorld-sized residual MLP (39-dimensional states, 4-dimensional
actions, 512 × 512), its weights scaled down so that Newton converges in a few steps as on a trained one.

``python benchmarks/labels_memory.py [--transitions 5000] [--draws 20] [--chunk 16384]
> results/benchmarks/labels_memory.json``
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import case, emit, process_mib  # noqa: E402

OBS_DIM, ACTION_DIM = 39, 4


def label_once(transitions: int, draws: int, chunk_size: int, out: str) -> None:
    """In this process: label the seeded transitions in batches of ``chunk_size`` labels; print the figures."""
    import time

    import torch
    from tensordict import TensorDict

    from ccil_rl.labels.labeler import CorrectiveLabeler
    from ccil_rl.modules.dynamics import ResidualDynamics

    torch.manual_seed(0)
    torch.set_num_threads(1)
    model = ResidualDynamics(OBS_DIM, ACTION_DIM)
    with torch.no_grad():
        for p in model.parameters():
            p.mul_(0.1)
    g = torch.Generator().manual_seed(1)
    obs, act = torch.randn(transitions, OBS_DIM, generator=g), torch.rand(transitions, ACTION_DIM, generator=g) - 0.5
    with torch.no_grad():
        nxt = obs + model.residual(obs, act)
    demos = TensorDict({"observation": obs, "action": act, ("next", "observation"): nxt}, batch_size=[transitions])
    labeler = CorrectiveLabeler(model, mode="disturbed_action", solver="newton", num_draws=draws,
                                action_noise=1e-2, chunk_size=chunk_size, estimate_error=False)
    before = process_mib()
    start = time.process_time()
    labels = labeler(demos)
    seconds = time.process_time() - start
    torch.save(labels["observation"], out)
    print(json.dumps({"peak_mib": process_mib("VmHWM"), "before_mib": before, "cpu_s": seconds,
                      "converged": float(labels["converged"].float().mean())}))


def run_case(transitions: int, draws: int, chunk_size: int, out: Path) -> dict:
    proc = subprocess.run([sys.executable, __file__, "--child", str(transitions), str(draws), str(chunk_size), str(out)],
                          capture_output=True, text=True, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--transitions", type=int, default=5000)
    parser.add_argument("--draws", type=int, default=20)
    parser.add_argument("--chunk", type=int, default=16384, help="the batch size, in labels (ours) or transitions")
    parser.add_argument("--child", nargs=4, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        t, d, c, out = args.child
        label_once(int(t), int(d), int(c), out)
        return
    import tempfile

    import torch

    with tempfile.TemporaryDirectory() as tmp:
        ours = run_case(args.transitions, args.draws, args.chunk, Path(tmp) / "ours.pt")
        old = run_case(args.transitions, args.draws, args.chunk * args.draws, Path(tmp) / "old.pt")
        same = torch.allclose(torch.load(Path(tmp) / "ours.pt"), torch.load(Path(tmp) / "old.pt"), atol=1e-6)
    cases = [case("peak_above_start_labels_a_batch_vs_transitions_a_batch", ours["peak_mib"] - ours["before_mib"],
                  old["peak_mib"] - old["before_mib"], "MiB", higher_is_better=False),
             case("labelling_cpu_seconds", ours["cpu_s"], old["cpu_s"], "s", higher_is_better=False)]
    emit("labels_memory", cases, transitions=args.transitions, draws=args.draws, chunk=args.chunk,
         labels=args.transitions * args.draws, same_labels=same, ours=ours, transitions_a_batch=old)


if __name__ == "__main__":
    main()
