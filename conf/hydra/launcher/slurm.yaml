# One Slurm job per sweep point (hydra-submitit-launcher): `python -m ccil_rl --multirun hydra/launcher=slurm
# hydra.launcher.partition=NAME seeds=[100],[101],...`. A job needs 2 CPUs; GPUs are not used.
defaults:
  - submitit_slurm

timeout_min: 240
cpus_per_task: 2
tasks_per_node: 1
mem_gb: 8
nodes: 1
array_parallelism: 64
