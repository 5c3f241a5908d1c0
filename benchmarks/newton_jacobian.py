"""Newton labels per second with the dynamics model's own Jacobian against ``torch.func``'s, in one run.

Newton's method needs ``∂f̂/∂s`` at every iterate. The generic path (:func:`~ccil_rl.labels.solvers.state_jacobian`)
makes one ``torch.func.jvp`` pass of the model per state dimension; ``ResidualDynamics.state_jacobian`` pushes
every basis vector through the network's own linearisation in one pass. Both label the same transitions of a
MetaWorld-sized model (obs 39, action 4, 512×512, weights scaled down so Newton converges as on a trained model)
with BackTrack by Newton; the labels must agree to 1e-4. One thread, best of interleaved rounds.

``python benchmarks/newton_jacobian.py [--transitions 4000] [--rounds 3]``
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch
from tensordict import TensorDict

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import best_time, case, emit  # noqa: E402

from ccil_rl.labels.labeler import CorrectiveLabeler  # noqa: E402
from ccil_rl.modules.dynamics import ResidualDynamics  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--transitions", type=int, default=4000)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    n, obs_dim, act_dim = args.transitions, 39, 4
    obs, act = torch.randn(n, obs_dim), torch.rand(n, act_dim) * 2 - 1
    data = TensorDict({"observation": obs, "action": act, "next": {"observation": obs + 0.01 * torch.randn(n, obs_dim)}}, [n])
    model = ResidualDynamics(obs_dim, act_dim, (512, 512)).fit_normalization(data)
    with torch.no_grad():
        for layer in model.net:
            if isinstance(layer, torch.nn.Linear):
                layer.weight.mul_(0.5)
    model.eval().requires_grad_(False)
    settings = dict(mode="backtrack", solver="newton", tolerance=1e-5, estimate_error=False)
    ours, generic = CorrectiveLabeler(model, **settings), CorrectiveLabeler(lambda s, a: model.residual(s, a), **settings)
    a, b = ours(data), generic(data)
    assert torch.equal(a["converged"], b["converged"]), "the two Jacobians converged on different labels"
    difference = float((a["observation"] - b["observation"]).abs().max())
    assert difference < 1e-4, difference
    times = {"ours": [], "generic": []}
    for _ in range(args.rounds):
        times["ours"].append(best_time(lambda: ours(data), repeats=1))
        times["generic"].append(best_time(lambda: generic(data), repeats=1))
    cases = [case("newton_model_jacobian_vs_torch_func", n / min(times["ours"]), n / min(times["generic"]), "labels/s",
                  higher_is_better=True)]
    emit("newton_jacobian", cases, transitions=n, converged=float(a["converged"].float().mean()),
         max_abs_difference=difference, model="ResidualDynamics(39, 4, 512x512)")


if __name__ == "__main__":
    main()
