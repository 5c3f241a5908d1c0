# @package _global_
# Crazyflie flying through a gate. Settings of the authors' release (config flythrugate): slack dynamics with
# the sampling penalty (soft_sampling_slack) L=2, λ=0.5, 512x512 for 100 epochs at batch 512; BackTrack labels
# by one backward-Euler step, no ε filter; BC 20 epochs at 512; evaluation perturbed with σ=3e-4 on
# observations and actions, as the release meant it (eval.observation_noise=0 eval.action_noise=0 for the
# clean env). Chosen on development seeds (results/selection/drone_flythrough.json): 500 demonstrations executed
# with 100 RPM of actuation noise (the release's flythrugate_50 at 0.1 RPM: task.demos=null
# task.actuation_noise_rpm=null; appendix Table 3's 5000: task.demos=5000), the release's policy class with
# d3rlpy's input-scaler floor, NoiseBC's σ=0.01, and the release's sampling penalty (L=2, λ=0.5) on every
# transition instead of the slack.
defaults:
  - override /dynamics: sampling
  - override /labels: backtrack
  - override /protocol: drone_paths

task:
  name: drone_flythrough
  demos: 500
  actuation_noise_rpm: 100.0
dynamics:
  hidden: [512, 512]
  continuity:
    lipschitz: 2.0
    weight: 0.5
  epochs: 100
  batch_size: 512
labels:
  solver: explicit
  max_distance: null
noisebc:
  sigma: 0.01
policy:
  epochs: 20
  batch_size: 512
  expert_fraction: null
  obs_std_eps: 1.0e-3
eval:
  observation_noise: 3.0e-4
  action_noise: 3.0e-4
