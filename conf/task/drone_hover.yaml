# @package _global_
# Crazyflie hover. Settings of the authors' release (config hover): slack dynamics (slack cost 1, here with the
# paper's sampling penalty on kept samples, L=2 and λ=0.5 as in the release's fly-through config), 512x512 for
# 100 epochs at batch 512; BackTrack labels by one backward-Euler step, ε=6.5; BC 20 epochs at 512; evaluation
# perturbed with σ=3e-4 on observations and actions, as the release meant it (eval.observation_noise=0
# eval.action_noise=0 for the clean env). Chosen on development seeds (results/selection/drone_hover.json): 500
# demonstrations executed with 100 RPM of actuation noise (the release's hover_5 at 0.1 RPM: task.demos=null
# task.actuation_noise_rpm=null; appendix Table 3's 5000: task.demos=5000), d3rlpy's input-scaler floor, NoiseBC's
# σ=0.01 and the exact root for the labels.
defaults:
  - override /dynamics: slack
  - override /labels: backtrack
  - override /protocol: drone

task:
  name: drone_hover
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
  solver: newton
  max_distance: 6.5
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
