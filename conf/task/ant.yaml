# @package _global_
# Ant-v5. Settings of the authors' release (config ant): slack dynamics with β=1.0 (here with the paper's
# sampling penalty on kept samples), 512x512 for 200 epochs at batch 512; BackTrack labels by one
# backward-Euler step, ε=4 (a distance over the 27 observation values: Ant-v5 without its contact forces, which
# were all zero in the paper's D4RL data); BC 200 epochs at 512; NoiseBC σ=1.0; evaluation perturbed with σ=1e-4.
defaults:
  - override /dynamics: slack
  - override /labels: backtrack

task:
  name: ant
dynamics:
  hidden: [512, 512]
  continuity:
    cost: 1.0
  epochs: 200
  batch_size: 512
labels:
  solver: broyden  # chosen on development seeds (results/selection/ant.json): the exact root
  max_distance: 4.0
policy:
  epochs: 200
  batch_size: 512
  expert_fraction: null
noisebc:
  sigma: 0.03  # chosen on development seeds (results/selection/ant.json); the release's is 1.0
eval:
  observation_noise: 1.0e-4
  action_noise: 1.0e-4
