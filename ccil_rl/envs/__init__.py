"""The tasks' simulators as batched TorchRL envs.

TorchRL's gym helpers keep the ``ImportError`` of their ``import gym`` attempt as a module global
(``torchrl.envs.libs.utils.IMPORT_ERROR``). Its traceback holds every frame of the call that first imported them —
on gymnasium, the construction of a process's first ``GymWrapper`` — and so that env and all its sub-envs for the
rest of the process (a 100-row MetaWorld env: about 2.4 GB). The error is kept and its frames are dropped.
"""
from torchrl.envs.libs import utils as _torchrl_gym_utils

if _torchrl_gym_utils.IMPORT_ERROR is not None:
    _torchrl_gym_utils.IMPORT_ERROR.__traceback__ = None
