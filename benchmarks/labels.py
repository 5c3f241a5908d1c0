"""Corrective labels per second: the batched ``CorrectiveLabeler`` against a per-sample reference.

The reference is written in the authors' release style: a Python loop over data points, one autograd
Jacobian (``torch.autograd.functional.jacobian``) and one dense NumPy solve per Newton iteration. Both run on
the same trained model (Hopper dimensions: obs 11, action 3, 512×512) and the same 25,000 transitions; the
reference is timed on a subset and reported as labels/s. Labels must agree to 1e-5.

``explicit_vs_one_forward_pass`` bounds the explicit case: an explicit label is one network pass, so its rate
cannot exceed that of the bare 512×512 network on the same 25,000 inputs (ratio ≤ 1 means compute-bound).

``backtrack_explicit_sampled_label_error`` is the explicit labelling with ``label_error`` estimated at a 4096-transition
sample (``budget.max_label_error_transitions``) against the same labelling estimating it everywhere.

``python benchmarks/labels.py [--transitions 25000] [--reference-samples 300]``
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import best_time, case, emit  # noqa: E402

from ccil_rl.data.buffers import DYNAMICS_KEYS, make_buffer  # noqa: E402
from ccil_rl.data.demos import from_trajectories  # noqa: E402
from ccil_rl.labels.labeler import CorrectiveLabeler  # noqa: E402
from ccil_rl.modules.dynamics import ResidualDynamics, make_dynamics_module  # noqa: E402
from ccil_rl.objectives.continuity import SamplingPenalty  # noqa: E402
from ccil_rl.objectives.dynamics import DynamicsLoss  # noqa: E402
from ccil_rl.training import make_offline_trainer  # noqa: E402

HOPPER = Path(__file__).resolve().parents[2] / "shared" / "data" / "d4rl" / "hopper-expert-v2_25.npz"


def hopper_like_transitions(n: int) -> "TensorDict":
    """The paper's Hopper demonstrations when present, else a smooth synthetic system of the same size."""
    if HOPPER.exists():
        with np.load(HOPPER) as f:
            td = from_trajectories(f["observations"], f["actions"], f["episode_lengths"])
        return td[:n]
    g = torch.Generator().manual_seed(0)
    obs = torch.randn(n + 1, 11, generator=g).cumsum(0) * 0.01
    act = torch.randn(n + 1, 3, generator=g).clamp(-1, 1)
    return from_trajectories(obs.numpy(), act.numpy(), np.array([n + 1]))


def reference_labels(model: ResidualDynamics, obs, act, target, *, implicit: bool, tol: float, max_iter: int = 50):
    """Release-style BackTrack labels, one data point at a time: Newton on g(s) = 0 with an autograd
    Jacobian and a NumPy solve per iteration. Explicit (``backward_euler``): g(s) = s − (s* − f̂(s*, a*)),
    whose Jacobian is the identity; implicit: g(s) = s + f̂(s, a*) − s*."""
    out = torch.empty_like(obs)
    for i in range(obs.shape[0]):
        a, t = act[i : i + 1], target[i]
        if implicit:
            g = lambda z: z + model.residual(z[None], a)[0] - t
        else:
            fixed = (t - model.residual(obs[i : i + 1], a)[0]).detach()
            g = lambda z: z - fixed
        s = obs[i].clone()
        for _ in range(max_iter):
            r = g(s).detach().numpy()
            if np.linalg.norm(r) <= tol:
                break
            jac = torch.autograd.functional.jacobian(g, s).numpy()
            s = s - torch.from_numpy(np.linalg.solve(jac, r))
        out[i] = s
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--transitions", type=int, default=25_000)
    parser.add_argument("--reference-samples", type=int, default=300)
    parser.add_argument("--train-steps", type=int, default=300)
    args = parser.parse_args()
    torch.manual_seed(0)
    data = hopper_like_transitions(args.transitions)
    model = ResidualDynamics(11, 3, (512, 512)).fit_normalization(data)
    loss = DynamicsLoss(make_dynamics_module(model), continuity=SamplingPenalty(num_samples=5))
    make_offline_trainer(loss, make_buffer(data, keys=DYNAMICS_KEYS), optim_steps=args.train_steps,
                         batch_size=512, progress_bar=False).train()
    model.eval().requires_grad_(False)
    obs, act = data["observation"], data["action"]
    sub = slice(0, args.reference_samples)
    tol = 1e-5
    cases, agreement = [], {}
    for name, solver in (("backtrack_explicit", "explicit"), ("backtrack_implicit", "fixed_point"),
                         ("backtrack_implicit_newton", "newton")):
        # like for like: the reference computes no label_error, so neither do we here
        labeler = CorrectiveLabeler(model, mode="backtrack", solver=solver, tolerance=tol, estimate_error=False)
        ours_time = best_time(lambda: labeler(data), repeats=2)
        ours = labeler(data)
        ref_time = best_time(lambda: reference_labels(model, obs[sub], act[sub], obs[sub], implicit=solver != "explicit", tol=tol), repeats=1)
        ref = reference_labels(model, obs[sub], act[sub], obs[sub], implicit=solver != "explicit", tol=tol)
        agreement[name] = float((ours["observation"][sub] - ref).abs().max())
        cases.append(case(name, data.shape[0] / ours_time, args.reference_samples / ref_time, "labels/s", higher_is_better=True))
    x = model.normalized_inputs(obs, act)
    forward_rate = data.shape[0] / best_time(lambda: model.net(x), repeats=3)
    cases.append(case("explicit_vs_one_forward_pass", cases[0]["ours"], forward_rate, "labels/s", higher_is_better=True))
    full = CorrectiveLabeler(model, mode="backtrack", solver="explicit", tolerance=tol)
    full_rate = data.shape[0] / best_time(lambda: full(data), repeats=2)
    cases.append(case("backtrack_explicit_with_label_error", full_rate, cases[0]["reference"], "labels/s", higher_is_better=True))
    # label_error at a 4096-transition sample (the published budgets' budget.max_label_error_transitions)
    sampled = CorrectiveLabeler(model, mode="backtrack", solver="explicit", tolerance=tol, error_transitions=4096)
    sampled_rate = data.shape[0] / best_time(lambda: sampled(data), repeats=2)
    cases.append(case("backtrack_explicit_sampled_label_error", sampled_rate, full_rate, "labels/s", higher_is_better=True))
    emit("labels", cases, max_abs_difference=agreement, transitions=data.shape[0],
         reference_samples=args.reference_samples, model="ResidualDynamics(11, 3, 512x512)")


if __name__ == "__main__":
    main()
