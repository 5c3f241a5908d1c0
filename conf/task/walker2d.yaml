# @package _global_
# Walker2d-v5. Settings of the authors' release (config walker2d): spectral normalisation with per-layer cap 2,
# 512x512 dynamics for 200 epochs at batch 512; BackTrack labels by one backward-Euler step, no ε filter;
# BC 200 epochs at 512; evaluation perturbed with σ=0.03 on observations and actions.
defaults:
  - override /dynamics: spectral
  - override /labels: backtrack

task:
  name: walker2d
dynamics:
  hidden: [512, 512]
  continuity:
    cap: 2.0
  epochs: 200
  batch_size: 512
labels:
  solver: explicit
  max_distance: null
policy:
  epochs: 200
  batch_size: 512
  expert_fraction: null
noisebc:
  sigma: 0.01  # chosen on development seeds (results/selection/walker2d.json)
eval:
  observation_noise: 0.03
  action_noise: 0.03
