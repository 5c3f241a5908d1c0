# @package _global_
# a Minari dataset (data.dataset_id=mujoco/hopper/expert-v0) from data.root (null: $MINARI_DATASETS_PATH). Without a
# task on the command line the task is gym, on the env the dataset records (task=<name> picks a registered one).
defaults:
  - override /task: gym
data:
  source: minari
