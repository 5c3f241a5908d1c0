# The submitit launcher on this machine (each job a separate process, as on a cluster): a local stand-in for
# hydra/launcher=slurm, e.g. to check a sweep before submitting it.
defaults:
  - submitit_local

timeout_min: 240
cpus_per_task: 1
