# @package _global_
# hopper on the paper's D4RL data (data=d4rl_paper): the winners of its selection on development seeds
# (results/selection/hopper-d4rl_paper.json): the release's policy class (BC 2042 against mlp64's 1354), NoiseBC's
# σ=0.003 (1947) and the exact root for CCIL's BackTrack labels (2157; explicit as configured 1790, the label-error
# filter 1822, DisturbedAction 871).
noisebc:
  sigma: 0.003
labels:
  solver: newton
