# a D4RL dataset (data.dataset_id=hopper-expert-v2) through TorchRL's D4RLExperienceReplay and its cache (data.root)
source: d4rl
