# @package _global_
# Crazyflie circle. Settings of the authors' release (config circle): slack dynamics (slack cost 1, here with
# the paper's sampling penalty on kept samples, L=2 and λ=0.5 as in the release's fly-through config), 512x512
# for 100 epochs at batch 512; BackTrack labels by one backward-Euler step, ε=100; BC 20 epochs at 512;
# evaluation perturbed with σ=3e-4 on observations and actions, as the release meant it (eval.observation_noise=0
# eval.action_noise=0 for the clean env). Chosen on development seeds (results/selection/drone_circle.json): 500
# demonstrations executed with 100 RPM of actuation noise (the release's circle_50 at 0.1 RPM: task.demos=null
# task.actuation_noise_rpm=null; appendix Table 3's 5000: task.demos=5000), the appendix's MLP(64, 64), d3rlpy's
# input-scaler floor, NoiseBC's σ=0.003, and the release's labels filtered to the half with the lower estimated
# error (the authors' label-filtering follow-up).
defaults:
  - override /dynamics: slack
  - override /policy: mlp64
  - override /labels: backtrack
  - override /protocol: drone_paths

task:
  name: drone_circle
  demos: 500
  actuation_noise_rpm: 100.0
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
  max_distance: 100.0
  error_quantile: 0.5
noisebc:
  sigma: 0.003
policy:
  epochs: 20
  batch_size: 512
  expert_fraction: null
  obs_std_eps: 1.0e-3
eval:
  observation_noise: 3.0e-4
  action_noise: 3.0e-4
