mode: backtrack
num_draws: 1
