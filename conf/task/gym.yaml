# @package _global_
# Any gymnasium env with continuous actions: task=gym task.env_id=<id> (or task.entry_point=package.module:function
# for an env that is not registered; or, with data=minari, the env the dataset records), built from the env's own
# spaces (ccil_rl.run.task); +task.env_kwargs.<name>=<value> passes arguments to it, task.max_episode_steps sets
# its time limit, task.success_key names the info flag of its success. There is no expert unless task.expert names one, so demonstrations come from data
# (data=npz data.path=FILE, data=minari data.dataset_id=ID, ...) and the results' expert row holds the
# demonstrations' own returns. Every episode the data hold is used unless task.demos caps them.
#
# Defaults for an env nothing is known about, not tuned on any (settings the release used on most of its tasks):
# - dynamics: the paper's sampling penalty, L=2, λ=5e-4 (the release's hopper and MetaWorld settings), 512x512
#   for 100 epochs at batch 512;
# - labels: BackTrack by one backward-Euler step (labels.solver=explicit), no ε filter: ε (labels.max_distance)
#   is in observation units, so set it once the labels' distances (results.json, labels.per_seed.distance_mean)
#   are known; labels=disturbed_action is the other label type;
# - policy: the release's 256x256 + tanh BC (policy=release), 100 epochs at batch 512 over each method's training
#   set, expert data and labels mixed by size;
# - evaluation: the clean env (eval.observation_noise=0, eval.action_noise=0);
# - budget: the config's (budget=default: 3 development seeds; budget=smoke in seconds; budget=paper for the
#   published protocol).
defaults:
  - override /dynamics: sampling
  - override /labels: backtrack
  - override /policy: release

task:
  name: gym
dynamics:
  hidden: [512, 512]
  continuity:
    lipschitz: 2.0
    weight: 5.0e-4
  epochs: 100
  batch_size: 512
labels:
  solver: explicit
  max_distance: null
policy:
  epochs: 100
  batch_size: 512
  expert_fraction: null
