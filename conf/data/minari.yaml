# a Minari dataset (data.dataset_id=mujoco/hopper/expert-v0) from $MINARI_DATASETS_PATH
source: minari
