# @package _global_
# Crazyflie flying through a gate. Settings of the authors' release (config flythrugate): slack dynamics with
# the sampling penalty (soft_sampling_slack) L=2, λ=0.5, 512x512 for 100 epochs at batch 512; BackTrack labels
# by one backward-Euler step, no ε filter; BC 20 epochs at 512; 50 demonstrations (the release's
# flythrugate_50; appendix Table 3 says 5000: task.demos=5000); evaluation perturbed with σ=3e-4 on
# observations and actions, as the release meant it (eval.observation_noise=0 eval.action_noise=0 for the
# clean env).
defaults:
  - override /dynamics: slack
  - override /labels: backtrack
  - override /protocol: drone_paths

task:
  name: drone_flythrough
dynamics:
  hidden: [512, 512]
  continuity:
    cost: 1.0
    penalty:
      lipschitz: 2.0
      weight: 0.5
  epochs: 100
  batch_size: 512
labels:
  solver: explicit
  max_distance: null
policy:
  epochs: 20
  batch_size: 512
  expert_fraction: null
eval:
  observation_noise: 3.0e-4
  action_noise: 3.0e-4
