# @package _global_
# MetaWorld drawer-close-v3. Settings of the authors' release (config drawer_close): sampling penalty L=3,
# λ=5e-4, 512x512 dynamics for 250 epochs at batch 512; BackTrack labels solved exactly by Newton (the
# release's forward_euler), ε=10; BC 200 epochs at 512;
# evaluation perturbed with σ=3e-4 on observations and actions, as in the release
# (eval.observation_noise=0 eval.action_noise=0 for the clean env).
defaults:
  - override /dynamics: sampling
  - override /labels: backtrack
  - override /protocol: metaworld

task:
  name: metaworld_drawer_close
dynamics:
  hidden: [512, 512]
  continuity:
    lipschitz: 3.0
    weight: 5.0e-4
  epochs: 250
  batch_size: 512
labels:
  solver: broyden  # chosen on development seeds (results/selection/metaworld_drawer_close.json): the release's exact root by Broyden
  max_distance: 10.0
policy:
  epochs: 200
  batch_size: 512
  expert_fraction: null
  obs_scaler_on: expert_data  # chosen on development seeds (results/selection/metaworld_drawer_close.json)
noisebc:
  sigma: 0.003  # chosen on development seeds (results/selection/metaworld_drawer_close.json)
eval:
  observation_noise: 3.0e-4
  action_noise: 3.0e-4
