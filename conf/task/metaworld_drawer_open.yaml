# @package _global_
# MetaWorld drawer-open-v3 (not in the release). Dynamics chosen on training data only: the appendix D.3 sweep ranked by the
# Theorem 4.2 bound on a development split (scripts/choose_dynamics.py, seed 0, 400 steps per candidate;
# results/selection/metaworld_drawer_open.json) picked the sampling penalty L=3, λ=0.5, σ=0.0001.
# The rest are the drawer-close settings, by analogy (same articulated drawer), not tuned:
# Newton BackTrack labels, ε=10; BC 200 epochs at 512;
# evaluation perturbed with σ=3e-4 on observations and actions, as in the release
# (eval.observation_noise=0 eval.action_noise=0 for the clean env). Chosen on development seeds
# (results/selection/metaworld_drawer_open.json, its "protocol" part): the appendix's MLP(64, 64), NoiseBC's
# σ=0.003, CCIL standardised on the demonstrations, the BackTrack labels above filtered to the half with the
# smallest label error (labels.error_quantile=0.5).
defaults:
  - override /dynamics: sampling
  - override /policy: mlp64  # chosen on development seeds (results/selection/metaworld_drawer_open.json)
  - override /labels: backtrack
  - override /protocol: metaworld

task:
  name: metaworld_drawer_open
dynamics:
  hidden: [512, 512]
  continuity:
    lipschitz: 3.0
    weight: 0.5
    sigma: 0.0001
  epochs: 250
  batch_size: 512
labels:
  solver: newton
  max_distance: 10.0
  error_quantile: 0.5  # chosen on development seeds (results/selection/metaworld_drawer_open.json)
policy:
  epochs: 200
  batch_size: 512
  expert_fraction: null
  obs_scaler_on: expert_data  # chosen on development seeds (results/selection/metaworld_drawer_open.json)
noisebc:
  sigma: 0.003  # chosen on development seeds (results/selection/metaworld_drawer_open.json)
eval:
  observation_noise: 3.0e-4
  action_noise: 3.0e-4
