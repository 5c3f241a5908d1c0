# @package _global_
# Pendulum swing-up with a wall. Settings of the authors' release (config pendulum_disc): slack dynamics
# (here with the paper's sampling penalty on kept samples), 256x256, batch 2048; DisturbedAction labels,
# 20 draws, δ=1e-4, ε=0.01, expert and generated data balanced.
defaults:
  - override /dynamics: slack
  - override /labels: disturbed_action

task:
  name: pendulum_disc
dynamics:
  hidden: [256, 256]
  continuity:
    cost: 0.1
    penalty:
      lipschitz: 2.0
      weight: 1.0e-3
  epochs: 500
  batch_size: 2048
labels:
  num_draws: 20
  action_noise: 1.0e-4
  max_distance: 0.01
policy:
  epochs: 100
  batch_size: 512
  expert_fraction: 0.5
