# @package _global_
# the paper's own demonstrations (D4RL expert-v2 prefixes, shipped in ccil_rl/datasets/d4rl; hopper and walker2d);
# our SAC expert did not record them, so the expert row is not evaluated. The envs run the model files the data
# were recorded with (task.mujoco_model=d4rl: Walker2d's right foot has friction 0.9, where v5 has 1.9).
data:
  source: d4rl_paper
  evaluate_expert: false
task:
  mujoco_model: d4rl
