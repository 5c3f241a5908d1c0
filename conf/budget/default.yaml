# a few minutes on 2 CPU cores: development seeds, capped training
name: default
seeds: [0, 1, 2]
eval_episodes: 50
max_dynamics_steps: 300
max_policy_steps: 1000
