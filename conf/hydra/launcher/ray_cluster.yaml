# Jobs as Ray tasks on a running Ray cluster (hydra-ray-launcher): `ray start --head` (or an existing
# cluster), then `python -m ccil_rl --multirun hydra/launcher=ray_cluster seeds=[100],[101],...`.
defaults:
  - ray

ray:
  init:
    address: auto
  remote:
    num_cpus: 2
