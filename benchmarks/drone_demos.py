"""The Table 3 drone demonstration count, collected in chunks: time, peak memory and the pre-collection estimate.

Collects ``--episodes`` expert episodes of ``--task`` (4800 steps each) ``--chunk`` at a time, exactly as the
pipeline does (``collect_in_chunks`` with the stage's memory estimate checked first), then saves them to npz and
loads them back. Peak memory is the process's maximum resident set (``ru_maxrss``) above what it held before
collecting. One torch thread. The JSON goes to stdout.

``python benchmarks/drone_demos.py [--task drone_hover] [--episodes 5000] [--chunk 250]``
"""
from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import emit  # noqa: E402

from ccil_rl.data import memory  # noqa: E402
from ccil_rl.data.demos import collect_in_chunks, load_demonstrations, save_demonstrations  # noqa: E402
from ccil_rl.tasks import get_task  # noqa: E402


def max_rss() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="drone_hover")
    parser.add_argument("--episodes", type=int, default=5000)
    parser.add_argument("--chunk", type=int, default=250)
    args = parser.parse_args()
    torch.set_num_threads(1)
    task = get_task(args.task)
    probe = task.make_env(1, 0)
    need = memory.collection_bytes(args.episodes, task.horizon, memory.rollout_bytes_per_step(probe),
                                   memory.transition_bytes(probe), args.chunk)
    before = max_rss()
    start = time.perf_counter()
    demos = collect_in_chunks(task.make_env, task.make_expert(), args.episodes, task.horizon, seed=0,
                              chunk_episodes=args.chunk, progress=True)
    collect_s = time.perf_counter() - start
    peak = max_rss() - before
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        path = save_demonstrations(demos, Path(tmp) / "demos.npz")
        save_s, size = time.perf_counter() - start, path.stat().st_size
        start = time.perf_counter()
        loaded = load_demonstrations(path)
        load_s = time.perf_counter() - start
        assert loaded.shape == demos.shape
    emit("drone_demos", [], task=args.task, episodes=args.episodes, chunk_episodes=args.chunk,
         transitions=int(demos.shape[0]), set_bytes=int(demos.bytes()), estimated_peak_bytes=need,
         measured_peak_bytes=peak, collect_s=collect_s, transitions_per_s=demos.shape[0] / collect_s,
         save_s=save_s, load_s=load_s, npz_bytes=size)


if __name__ == "__main__":
    main()
