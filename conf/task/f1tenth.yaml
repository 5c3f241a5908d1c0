# @package _global_
# F1TENTH LiDAR racing from one demonstration. Settings of the authors' release (config f1): spectrally
# normalised dynamics with a per-layer cap of 1.0, 512x512, 100 epochs at batch 512; BackTrack labels
# (the release's backward_euler, max_iter 30), ε=1; BC 100 epochs at batch 100, expert and generated data
# mixed by size.
defaults:
  - override /dynamics: spectral
  - override /labels: backtrack

task:
  name: f1tenth
dynamics:
  hidden: [512, 512]
  continuity:
    cap: 1.0
  epochs: 100
  batch_size: 512
labels:
  max_iterations: 30
  max_distance: 1.0
policy:
  epochs: 100
  batch_size: 100
  expert_fraction: null
