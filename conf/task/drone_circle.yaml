# @package _global_
# Crazyflie circle. Settings of the authors' release (config circle): slack dynamics (slack cost 1, here with
# the paper's sampling penalty on kept samples, L=2 and λ=0.5 as in the release's fly-through config), 512x512
# for 100 epochs at batch 512; BackTrack labels by one backward-Euler step, ε=100; BC 20 epochs at 512; 50
# demonstrations (the release's circle_50; appendix Table 3 says 5000: task.demos=5000); evaluation perturbed
# with σ=3e-4 on observations and actions, as the release meant it (eval.observation_noise=0
# eval.action_noise=0 for the clean env).
defaults:
  - override /dynamics: slack
  - override /labels: backtrack
  - override /protocol: drone_paths

task:
  name: drone_circle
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
policy:
  epochs: 20
  batch_size: 512
  expert_fraction: null
eval:
  observation_noise: 3.0e-4
  action_noise: 3.0e-4
