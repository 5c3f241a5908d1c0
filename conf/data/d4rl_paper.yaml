# the paper's own demonstrations (D4RL expert-v2 prefixes, shipped in ccil_rl/datasets/d4rl; hopper and walker2d);
# our SAC expert did not record them, so the expert row is not evaluated
source: d4rl_paper
evaluate_expert: false
