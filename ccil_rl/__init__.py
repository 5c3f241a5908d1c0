"""ccil_rl: CCIL (continuity-based corrective labels for imitation learning) as TorchRL components."""
from ccil_rl.data.buffers import BC_KEYS, DYNAMICS_KEYS, make_buffer, make_mixed_buffer
from ccil_rl.data.demos import collect_demonstrations, load_demonstrations, save_demonstrations, validate_demonstrations
from ccil_rl.labels.labeler import CorrectiveLabeler, oracle_label_error
from ccil_rl.modules.dynamics import ResidualDynamics, make_dynamics_module
from ccil_rl.modules.policy import make_bc_policy
from ccil_rl.objectives.dynamics import DynamicsLoss
from ccil_rl.tasks import TASKS, TaskSpec, get_task
from ccil_rl.training import flush_denormals, make_offline_trainer
from ccil_rl.transforms import EvalPerturbation, StateNoise

__version__ = "0.1.0"
__all__ = [
    "TASKS", "TaskSpec", "get_task", "collect_demonstrations", "load_demonstrations", "save_demonstrations",
    "validate_demonstrations", "BC_KEYS", "DYNAMICS_KEYS", "make_buffer", "make_mixed_buffer", "ResidualDynamics", "make_dynamics_module",
    "DynamicsLoss", "CorrectiveLabeler", "oracle_label_error", "make_bc_policy", "make_offline_trainer",
    "flush_denormals", "StateNoise", "EvalPerturbation",
]
