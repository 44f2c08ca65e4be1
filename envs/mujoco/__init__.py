"""MuJoCo meta-RL task distributions on MJX (SPEC section 3): see `base` for the shared design."""

from hyperjax_envs.mujoco.ant_dir import AntDir, AntDirTask
from hyperjax_envs.mujoco.base import MjxState
from hyperjax_envs.mujoco.cheetah_dir import CheetahDir, CheetahDirTask
from hyperjax_envs.mujoco.humanoid_dir import HumanoidDir, HumanoidDirTask
from hyperjax_envs.mujoco.walker_params import WalkerParams, WalkerParamsTask

__all__ = [
    "AntDir",
    "AntDirTask",
    "CheetahDir",
    "CheetahDirTask",
    "HumanoidDir",
    "HumanoidDirTask",
    "MjxState",
    "WalkerParams",
    "WalkerParamsTask",
]
