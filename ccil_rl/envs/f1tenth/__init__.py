"""Batched pure-torch F1TENTH racing: single-track vehicle, occupancy-grid track, ray-cast LiDAR.

Modules: :mod:`~ccil_rl.envs.f1tenth.vehicle` (the car's dynamics, controller and physics step),
:mod:`~ccil_rl.envs.f1tenth.lidar` (the distance-field grid map and the sphere-traced scan),
:mod:`~ccil_rl.envs.f1tenth.track` (the tracks and their rasterisation) and
:mod:`~ccil_rl.envs.f1tenth.env` (collisions, observation, reward and the TorchRL env). This package
re-exports the names the rest of the project uses.
"""
from ccil_rl.envs.f1tenth.env import (EPISODE_STEPS, HEADING_NOISE, LATERAL_OFFSET, OBS_DIM, F1TenthEnv, control_step,
                                      f1tenth_reward, make_f1tenth_env, observe)
from ccil_rl.envs.f1tenth.lidar import LIDAR_FOV, MAX_RANGE, NUM_BEAMS, GridMap, beam_angles, scan
from ccil_rl.envs.f1tenth.track import DEFAULT_TRACK, Track, make_track
from ccil_rl.envs.f1tenth.vehicle import (A_MAX, C_SF, C_SR, GRAVITY, H_COG, I_Z, KINEMATIC_BELOW, LF, LR, MASS, MU,
                                          STEER_MAX, STEER_MIN, STEER_VEL_MAX, V_MAX, V_MIN, V_SWITCH, WHEELBASE,
                                          clip_action, constrain_inputs, low_level_control, physics_step,
                                          vehicle_derivative)

__all__ = [
    "A_MAX", "C_SF", "C_SR", "DEFAULT_TRACK", "EPISODE_STEPS", "GRAVITY", "HEADING_NOISE", "H_COG", "I_Z",
    "KINEMATIC_BELOW", "LATERAL_OFFSET", "LF", "LIDAR_FOV", "LR", "MASS", "MAX_RANGE", "MU", "NUM_BEAMS", "OBS_DIM",
    "STEER_MAX", "STEER_MIN", "STEER_VEL_MAX", "V_MAX", "V_MIN", "V_SWITCH", "WHEELBASE", "F1TenthEnv", "GridMap",
    "Track", "beam_angles", "clip_action", "constrain_inputs", "control_step", "f1tenth_reward",
    "low_level_control", "make_f1tenth_env", "make_track", "observe", "physics_step", "scan",
    "vehicle_derivative",
]
