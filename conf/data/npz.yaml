# load demonstrations from data.path (trajectory npz: observations, actions, episode_lengths; or a file from save_demonstrations)
source: npz
