# @package _global_
# MetaWorld coffee-push-v3. Settings of the authors' release (config coffee_push): spectral normalisation
# with per-layer cap 4, 512x512 dynamics for 100 epochs at batch 512; BackTrack labels by one backward-Euler
# step, ε=0.15; BC 200 epochs at 512;
# evaluation perturbed with σ=3e-4 on observations and actions, as in the release
# (eval.observation_noise=0 eval.action_noise=0 for the clean env). Chosen on development seeds
# (results/selection/metaworld_coffee_push.json): the appendix's MLP(64, 64), NoiseBC's σ=0.01, CCIL standardised
# on its own training set, DisturbedAction labels (the release's: labels=backtrack).
defaults:
  - override /dynamics: spectral
  - override /policy: mlp64  # chosen on development seeds (results/selection/metaworld_coffee_push.json)
  - override /labels: disturbed_action  # chosen on development seeds (results/selection/metaworld_coffee_push.json)
  - override /protocol: metaworld

task:
  name: metaworld_coffee_push
dynamics:
  hidden: [512, 512]
  continuity:
    cap: 4.0
  epochs: 100
  batch_size: 512
labels:
  solver: explicit
  max_distance: 0.15
policy:
  epochs: 200
  batch_size: 512
  expert_fraction: null
noisebc:
  sigma: 0.01  # chosen on development seeds (results/selection/metaworld_coffee_push.json)
eval:
  observation_noise: 3.0e-4
  action_noise: 3.0e-4
