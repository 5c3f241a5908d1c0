"""Reading a finished run directory back: its config, task and demonstrations, the models and policies it saved,
and the labels its saved dynamics models regenerate (checked against the ones the run recorded).

The diagnostics that measure a run after the fact (``python -m ccil_rl.diagnose``: ``label_reach``,
``label_geometry``, ``drift_onset``, ``policy_sensitivity``, ``robustness``) build on these; everything a run
directory lacks or contradicts is a :class:`~ccil_rl.errors.SavedRunError` with a one-line message.
"""
from __future__ import annotations

import json
import math
import re
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from torchrl.modules import Actor

from ccil_rl.artifacts import read_json
from ccil_rl.config import config_from_record
from ccil_rl.data.demos import load_demonstrations
from ccil_rl.errors import SavedRunError
from ccil_rl.modules.dynamics import ResidualDynamics
from ccil_rl.run.stages import generate_labels
from ccil_rl.run.factories import make_policy
from ccil_rl.run.cache import run_key
from ccil_rl.run.task import make_task
from ccil_rl.tasks import TaskSpec


def load_run_directory(run_dir: Path, *, learned_dynamics: bool = False) -> tuple[DictConfig, TaskSpec, TensorDictBase]:
    """The config (over the schema's defaults), task and demonstrations of a finished run directory; with
    ``learned_dynamics`` the run's labels must come from a learned (hence saved) dynamics model."""
    run_dir = Path(run_dir)
    cfg = config_from_record(_recorded_config(run_dir))
    demos_file = run_dir / "demos.npz"
    if not demos_file.exists():
        raise SavedRunError(f"{demos_file} not found: the run directory has not saved its demonstrations yet")
    if learned_dynamics and cfg.labels.dynamics != "learned":
        raise SavedRunError(f"the run's labels use labels.dynamics={cfg.labels.dynamics}, not a saved model")
    return cfg, make_task(cfg), load_demonstrations(demos_file)


def _recorded_config(run_dir: Path):
    """The config a run directory recorded: Hydra's ``.hydra/config.yaml``, or else the ``config`` of its
    ``results.json`` (a run made by :func:`ccil_rl.run.run` without Hydra, as each candidate of a selection)."""
    config_file, results_file = run_dir / ".hydra" / "config.yaml", run_dir / "results.json"
    if config_file.exists():
        return OmegaConf.load(config_file)
    results = read_json(results_file)
    if results is not None:
        return results["config"]
    raise SavedRunError(f"{config_file} not found (nor results.json): RUN_DIR must be a ccil_rl run directory")


def run_identity(cfg: DictConfig, task: TaskSpec, demos: TensorDictBase) -> dict:
    """The head of a measurement made on a run directory: task, data source and :func:`run_key`, which a
    record merged with another one (:func:`~ccil_rl.artifacts.merge_seed_record`) must share."""
    return {"task": task.name, "data": cfg.data.source, "run_key": run_key(cfg, demos)}


def saved_seeds(run_dir: Path, artefact: str, wanted: list[int] | None = None) -> list[int]:
    """The seeds whose ``seed<N>_<artefact>.pt`` (a method's policy, or ``dynamics``) a run directory holds, or
    ``wanted`` (sorted) when it holds all of those; an error when there are none to measure."""
    pattern = re.compile(rf"seed(\d+)_{re.escape(artefact)}\.pt")
    saved = sorted(int(m.group(1)) for p in Path(run_dir).glob(f"seed*_{artefact}.pt") if (m := pattern.fullmatch(p.name)))
    missing = sorted(set(wanted) - set(saved)) if wanted else []
    if not saved or missing:
        raise SavedRunError(f"no saved seed<N>_{artefact}.pt in {run_dir}" + (f" for seeds {missing}" if missing else ""))
    return sorted(wanted) if wanted else saved


def load_saved_dynamics(path: Path, cfg: DictConfig, task: TaskSpec) -> ResidualDynamics:
    """A dynamics model a run saved (``seed<N>_dynamics.pt``), rebuilt from the run's config, frozen."""
    model = ResidualDynamics(task.obs_dim, task.action_dim, tuple(cfg.dynamics.hidden), cfg.dynamics.activation)
    model.load_state_dict(torch.load(path, weights_only=True))
    return model.requires_grad_(False)


def load_saved_policy(path: Path, cfg: DictConfig, task: TaskSpec, observations: torch.Tensor) -> Actor:
    """A policy a run saved (``seed<N>_<method>.pt``), rebuilt from the run's config, in eval mode."""
    policy = make_policy(cfg, task, observations)
    policy.load_state_dict(torch.load(path, weights_only=True))
    return policy.eval()


def check_regenerated_labels(recorded: dict, regenerated: dict, seed: int) -> None:
    """Raise unless labels regenerated from a saved model are the ones a run recorded for ``seed``: same
    counts and mean distance (a changed labeler or model would otherwise be measured silently)."""
    for key in ("generated", "accepted"):
        if recorded[key] != regenerated[key]:
            raise SavedRunError(f"seed {seed}: {key} labels {regenerated[key]} differ from the recorded {recorded[key]}")
    if not math.isclose(recorded["distance_mean"], regenerated["distance_mean"], rel_tol=1e-4):
        raise SavedRunError(f"seed {seed}: mean label distance {regenerated['distance_mean']} differs from the "
                            f"recorded {recorded['distance_mean']}")


def regenerate_saved_labels(run_dir: Path, cfg: DictConfig, task: TaskSpec, demos: TensorDictBase,
                            seed: int) -> TensorDictBase:
    """A finished seed's labels, regenerated from its saved dynamics model and checked against the ones its seed
    file recorded (:func:`check_regenerated_labels`)."""
    seed_file = Path(run_dir) / "seeds" / f"seed{seed}.json"
    if not seed_file.exists():
        raise SavedRunError(f"{seed_file} not found: the seed's recorded labels are needed to check the regenerated ones")
    model = load_saved_dynamics(Path(run_dir) / f"seed{seed}_dynamics.pt", cfg, task)
    labels, stats = generate_labels(demos, cfg.labels, task, model=model, seed=seed,
                                    error_transitions=cfg.budget.max_label_error_transitions)
    check_regenerated_labels(json.loads(seed_file.read_text())["labels"], stats, seed)
    return labels
