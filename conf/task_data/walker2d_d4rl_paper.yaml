# @package _global_
# walker2d on the paper's D4RL data (data=d4rl_paper): the winners of its selection on development seeds
# (results/selection/walker2d-d4rl_paper.json): the appendix's MLP(64, 64) (BC 3575 against the release class's
# 1096), NoiseBC's σ=0.01 (3172; 0.003: 3114, 0.03: 2866) and, for CCIL, the label-error filter of the authors'
# follow-up on its BackTrack labels (3535; explicit as configured 3338, the exact root 2681, DisturbedAction 366).
# The policy class as conf/policy/mlp64.yaml sets it (a config chosen by interpolation, as this one is, cannot
# override a config group; a test checks the two agree)
policy:
  name: mlp64
  hidden: [64, 64]
  activation: relu
  tanh_output: false
noisebc:
  sigma: 0.01
labels:
  error_quantile: 0.5
