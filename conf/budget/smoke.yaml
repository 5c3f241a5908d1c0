# the whole pipeline in seconds: tests and quick checks, numbers mean nothing
name: smoke
seeds: [0, 1]
eval_episodes: 8
demos: 4
max_dynamics_steps: 60
max_policy_steps: 100
validation_episodes: 0  # no learning-curve probes
max_episode_steps: 500  # the pendulum's full episode; longer tasks are cut here
