# The default for --multirun: jobs in parallel worker processes on this machine (hydra-joblib-launcher).
# Give each job threads=1 when n_jobs equals the core count.
defaults:
  - joblib

n_jobs: 2
