# python -m ccil_rl [--multirun] [task=...] [data=expert|npz data.path=FILE] [method=...] [budget=smoke|default|paper] [dynamics=...] [labels=...] [policy=...]
defaults:
  - ccil_schema
  - dynamics: sampling
  - labels: disturbed_action
  - policy: release
  - method: all
  - protocol: default  # before the task, so that a task's YAML can choose or replace its candidate set
  - task: pendulum_cont
  - data: expert  # after the task, so that data=minari can choose task=gym
  - optional task_data: ${task}_${data}  # a selection's winners for one task on another data source (conf/task_data/)
  - budget: default
  - override hydra/launcher: parallel  # --multirun jobs in parallel processes; see conf/hydra/launcher for clusters
  - _self_

hydra:
  run:
    dir: outputs/${task.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}_${hydra.job.override_dirname}
  job:
    chdir: false
