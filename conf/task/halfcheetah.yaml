# @package _global_
# HalfCheetah-v5. Settings of the authors' release (config halfcheetah): unconstrained 256x256 dynamics for
# 500 epochs at batch 2048; DisturbedAction labels, 20 draws, δ=1e-5, ε=10, expert and generated data
# balanced; BC 200 expert epochs at 512; evaluation perturbed with σ=0.005 on observations and actions.
defaults:
  - override /dynamics: none
  - override /labels: disturbed_action

task:
  name: halfcheetah
dynamics:
  hidden: [256, 256]
  epochs: 500
  batch_size: 2048
labels:
  num_draws: 20
  action_noise: 1.0e-5
  max_distance: 10.0
  error_quantile: 0.5  # chosen on development seeds (results/selection/halfcheetah.json): the better-estimated half
policy:
  epochs: 200
  batch_size: 512
  expert_fraction: 0.5
noisebc:
  sigma: 0.01  # chosen on development seeds (results/selection/halfcheetah.json)
eval:
  observation_noise: 0.005
  action_noise: 0.005
