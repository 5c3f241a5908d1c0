# @package _global_
# Pendulum swing-up. Settings of the authors' release (config pendulum_cont): sampling penalty L=2,
# λ=1e-3, 512x512 dynamics for 100 epochs at batch 512; DisturbedAction labels, 20 draws, δ=1e-5, ε=1.
defaults:
  - override /dynamics: sampling
  - override /labels: disturbed_action

task:
  name: pendulum_cont
dynamics:
  hidden: [512, 512]
  continuity:
    lipschitz: 2.0
    weight: 1.0e-3
  epochs: 100
  batch_size: 512
labels:
  solver: newton  # chosen on development seeds (results/selection/pendulum_cont.json): the exact root
  num_draws: 20
  action_noise: 1.0e-5
  max_distance: 1.0
noisebc:
  sigma: 0.003  # chosen on development seeds (results/selection/pendulum_cont.json)
policy:
  epochs: 100
  batch_size: 512
  expert_fraction: null
