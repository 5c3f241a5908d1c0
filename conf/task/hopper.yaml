# @package _global_
# Hopper-v5. Settings of the authors' release (config hopper): sampling penalty L=2, λ=5e-4, 512x512 dynamics
# for 200 epochs at batch 512; BackTrack labels by one backward-Euler step, ε=10; BC 200 epochs at 512;
# evaluation perturbed with σ=0.01 on observations and actions.
defaults:
  - override /dynamics: sampling
  - override /labels: backtrack

task:
  name: hopper
dynamics:
  hidden: [512, 512]
  continuity:
    lipschitz: 2.0
    weight: 5.0e-4
  epochs: 200
  batch_size: 512
labels:
  solver: broyden  # chosen on development seeds (results/selection/hopper.json): the exact root
  max_distance: 10.0
policy:
  epochs: 200
  batch_size: 512
  expert_fraction: null
noisebc:
  sigma: 0.003  # chosen on development seeds (results/selection/hopper.json)
eval:
  observation_noise: 0.01
  action_noise: 0.01
