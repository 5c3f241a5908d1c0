"""Config → the run's :class:`TaskSpec`: a registered task by name, or the generic ``task=gym`` built from the env
that ``task.env_id``, ``task.entry_point`` or a Minari dataset's own metadata (``data=minari``) names."""
from __future__ import annotations

from typing import Any, Callable

from omegaconf import DictConfig, OmegaConf
from tensordict.nn import TensorDictModule, TensorDictModuleBase

from ccil_rl.data.loaders import minari_env_spec
from ccil_rl.datasets import paper_data_path
from ccil_rl.domains import drone, mujoco
from ccil_rl.domains.gym import NAME as GYM, gym_task
from ccil_rl.entry_points import load_entry_point, one_line
from ccil_rl.envs.gym import EnvMaker, env_maker
from ccil_rl.errors import ConfigError
from ccil_rl.tasks import TaskSpec, get_task

# the fields only task=gym reads
GYM_FIELDS = ("env_id", "entry_point", "env_kwargs", "max_episode_steps", "success_key", "expert", "true_dynamics")


def make_task(cfg: DictConfig) -> TaskSpec:
    """The task of ``cfg``; for ``task=gym`` a one-line :class:`ConfigError` naming the field when its env cannot
    be made or does not suit CCIL (see :func:`ccil_rl.domains.gym.gym_task`)."""
    task = cfg.task
    if task.name != GYM:
        given = [f for f in GYM_FIELDS if task.get(f) not in (None, {})]
        if given:
            raise ConfigError(f"task.{given[0]}: only read with task=gym; task '{task.name}' has its own env")
        observe_progress, noise = task.get("observe_progress", True), task.get("actuation_noise_rpm")  # .get: older configs
        if not observe_progress or noise is not None:
            if task.name not in drone.TASKS:
                field, what = (("observe_progress", "observe an episode progress to leave out") if not observe_progress
                               else ("actuation_noise_rpm", "have an actuation noise"))
                raise ConfigError(f"task.{field}: only the drone tasks ({', '.join(drone.TASKS)}) {what}, "
                                  f"not '{task.name}'")
            return drone.drone_variant(task.name, observe_progress=observe_progress, actuation_noise_rpm=noise)
        model = task.get("mujoco_model", "v5")  # .get: older configs
        if model != "v5":
            if cfg.data.source == "d4rl_paper":
                paper_data_path(task.name)  # the paper's data ship for some MuJoCo tasks only: say so first
            if task.name not in mujoco.TASKS:
                raise ConfigError(f"task.mujoco_model: only the MuJoCo tasks ({', '.join(mujoco.TASKS)}) have model "
                                  f"files to choose, not '{task.name}'")
            return mujoco.mujoco_task(task.name, model)
        return get_task(task.name)
    make, label, field = _env_source(cfg)
    return gym_task(make, label=label, field=field, success_key=task.success_key,
                    make_expert=_expert(task.expert) if task.expert else None,
                    true_dynamics=load_entry_point(task.true_dynamics, "task.true_dynamics") if task.true_dynamics else None)


def _env_source(cfg: DictConfig) -> tuple[EnvMaker, str, str]:
    """How to make one env, its name and the config field it came from."""
    task, data = cfg.task, cfg.data
    options = {"kwargs": OmegaConf.to_container(task.env_kwargs, resolve=True),
               "max_episode_steps": task.max_episode_steps}
    if task.env_id and task.entry_point:
        raise ConfigError("task.entry_point: give task.env_id or task.entry_point, not both")
    if task.entry_point:
        return env_maker(entry_point=task.entry_point, field="task.entry_point", **options), task.entry_point, "task.entry_point"
    if task.env_id:
        return env_maker(env_id=task.env_id, **options), task.env_id, "task.env_id"
    if data.source == "minari" and data.dataset_id:
        spec = minari_env_spec(data.dataset_id, root=data.root)
        if spec is None:
            raise ConfigError(f"task.env_id: not given, and Minari dataset '{data.dataset_id}' records no environment "
                              "spec to recover the env from; give task.env_id=<gymnasium id> or task.entry_point")
        return env_maker(env_spec=spec, field="data.dataset_id", **options), spec.id, "data.dataset_id"
    raise ConfigError("task.env_id: task=gym needs task.env_id=<gymnasium id> or task.entry_point=package.module:function "
                      "(or data=minari with a dataset that records its env)")


def _expert(spec: str) -> Callable[[], TensorDictModuleBase]:
    """``task.expert``'s factory: its result as the expert policy (a plain ``observation -> action`` callable is
    wrapped as a ``TensorDictModule``)."""
    factory = load_entry_point(spec, "task.expert")

    def make_expert() -> TensorDictModuleBase:
        try:
            policy: Any = factory()
        except Exception as err:
            raise ConfigError(f"task.expert: '{spec}' raised {one_line(err)}") from None
        if isinstance(policy, TensorDictModuleBase):
            return policy
        if not callable(policy):
            raise ConfigError(f"task.expert: '{spec}' returned {type(policy).__name__}, not a policy")
        return TensorDictModule(policy, in_keys=["observation"], out_keys=["action"])

    return make_expert
