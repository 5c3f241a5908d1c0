# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.8
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # The benchmark: a sweep, its aggregate, and the report
#
# A claim like "CCIL beats BC on this task" needs several training seeds, each evaluated on many episodes, and a
# test over seeds. The command line does this in three steps:
#
# 1. `python -m ccil_rl --multirun ...` runs one Hydra job per seed (or per task, method, setting…), here in
#    parallel worker processes through the joblib launcher;
# 2. `ccil_rl.sweep.aggregate_sweep` groups the finished jobs by configuration and writes one `results.json` per
#    configuration, with the statistics over seeds;
# 3. `ccil_rl.report` turns the committed results in `results/` into the tables and plots of the README.
#
# This notebook runs a tiny sweep (the `smoke` budget: seconds per job, numbers that mean nothing), then reads
# the committed 10-seed results. Set `CCIL_TUTORIALS_FAST=1` for the smallest sweep.

# %%
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from IPython.display import Image, Markdown, display

from ccil_rl import report
from ccil_rl.run.aggregate import format_table
from ccil_rl.sweep import aggregate_sweep

FAST = os.environ.get("CCIL_TUTORIALS_FAST", "0") == "1"
REPO = Path.cwd().parent
sweep_dir = Path(tempfile.mkdtemp(prefix="ccil_sweep_"))

# %% [markdown]
# ## 1. A multirun sweep
# `'seeds=[0],[1]'` is a Hydra sweep over two values of the `seeds` list, so two jobs, each training and
# evaluating one seed. `threads=1` gives each job one torch thread (the launcher runs two jobs at a time),
# `progress=false` silences the progress bars and `logger.backend=none` skips the CSV learning curves. Every
# job writes its own directory under `hydra.sweep.dir`.

# %%
command = [sys.executable, "-m", "ccil_rl", "--multirun", "task=pendulum_cont", "seeds=[0],[1]", "budget=smoke",
           "threads=1", "progress=false", "logger.backend=none", f"hydra.sweep.dir={sweep_dir}"]
if FAST:
    command += ["budget.eval_episodes=2", "methods=[bc,ccil]"]
print(" ".join(command[1:]))
done = subprocess.run(command, cwd=REPO, capture_output=True, text=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
print(done.stdout)
if done.returncode != 0:
    raise RuntimeError(done.stderr[-3000:])
sorted(p.name for p in sweep_dir.iterdir())

# %% [markdown]
# ## 2. Aggregating the jobs
# Each job saved one JSON per finished seed, stamped with a hash of its configuration and its demonstrations.
# `aggregate_sweep` puts the seeds of identical configurations together — whatever job or order they came
# from — computes the statistics over seeds (means, bootstrap intervals, the paired permutation test of CCIL
# against each baseline) and writes `aggregate/<task>-<hash>.json` and `sweep_summary.json`. A job that failed
# writes `failed.json` and is listed, not silently dropped. (`python -m ccil_rl.sweep DIR` does the same and
# prints the tables.)

# %%
summary = aggregate_sweep(sweep_dir)
print(f"{summary['jobs']} jobs, {len(summary['failed'])} failed, {len(summary['configurations'])} configuration(s)")
configuration = summary["configurations"][0]
results = json.loads((sweep_dir / configuration["results"]).read_text())
print(format_table(results))

# %% [markdown]
# The aggregate has the same schema as a single run's `results.json` (written down in `ccil_rl.schema.Results`),
# so the report's functions read it too: each method's mean over seeds with its 95% bootstrap interval, and each
# seed's own mean as a dot.

# %%
report.plot_returns({"sweep": results}, sweep_dir / "sweep_returns.png")
display(Image(filename=str(sweep_dir / "sweep_returns.png")))

# %% [markdown]
# ## 3. The committed results and the report
# `results/` holds the benchmark runs: `results/<task>.json` (the aggregate with its resolved config, machine and
# package versions), every episode's return under `results/raw/` and the random-policy references used for
# normalised scores. `python -m ccil_rl.report` regenerates `results/README.md`, the two figures and the README
# section from them; the same functions, called here, return the table and draw the figures. Every table is a list
# of declared columns (`ccil_rl.report.markdown.Column`) with one header and one cell function each, and the
# method columns come from the method registry, `ccil_rl.methods.METHODS`.

# %%
results_dir = REPO / "results"
committed = report.load_results(results_dir)
display(Markdown(report.TABLE_LEGEND + "\n\n" + report.main_table(committed, results_dir)))
display(Markdown("\n".join(report.verdicts(committed))))

# %%
report.plot_returns(committed, sweep_dir / "returns.png")
display(Image(filename=str(sweep_dir / "returns.png")))
if report.plot_normalised(committed, results_dir, sweep_dir / "normalized.png"):
    display(Image(filename=str(sweep_dir / "normalized.png")))

# %% [markdown]
# Returns say *whether* CCIL helped; the label table says *why* or why not: per task, how many labels were
# accepted, how far they sit from their expert states, how wrong they really are (the oracle error, where the
# task's true dynamics are known) and the dynamics model's validation error ε and local Lipschitz constant. On
# the pendulums the labels are as exact as the model but lie very close to the expert states — the README's
# results section discusses what that means for coverage.

# %%
display(Markdown("\n".join(report.label_table(committed))))

# %% [markdown]
# To add a task to the benchmark: run it over the held-out seeds, e.g.
# `python -m ccil_rl --multirun task=<task> budget=paper 'seeds=[100],[101],...,[109]' threads=1
# hydra.sweep.dir=multirun/<task>`, aggregate it, copy the aggregate to `results/<task>.json`, measure its random
# reference with `python -m ccil_rl.references results/<task>.json`, and run `python -m ccil_rl.report`.
