"""The held-out guard: a run of the published protocol uses the task's recorded settings, or says it does not."""
from __future__ import annotations

from omegaconf import DictConfig

from ccil_rl.errors import ConfigError
from ccil_rl.protocol.record import ROOT, load_record, record_path, recorded_settings, result_settings
from ccil_rl.tasks import TASKS

PUBLISHED_BUDGETS = ("paper", "paper_capped")


def held_out(cfg: DictConfig) -> bool:
    """Whether ``cfg`` runs the published protocol: one of the project's own tasks (``task=gym``, a user's env,
    is not in the published table), a published budget and at least one held-out seed."""
    seeds = cfg.seeds if cfg.seeds is not None else cfg.budget.seeds
    return (cfg.task.name in TASKS and cfg.budget.name in PUBLISHED_BUDGETS
            and bool(set(seeds) & set(cfg.protocol.held_out_seeds)))


def check_protocol(cfg: DictConfig) -> dict | None:
    """None for a development run; for a held-out run the mark its results carry (``record``, ``overridden``, and
    ``varied``: the fields of ``protocol.varied`` in which it differs from the record).

    Raises a one-line :class:`ConfigError` naming the first differing field (or the missing record) unless
    ``protocol.allow_override`` is set, in which case the differing fields are listed in the mark."""
    if not held_out(cfg):
        return None
    path = record_path(cfg)
    shown = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path
    record = load_record(cfg)
    varied: list[str] = []
    if record is None:
        differing = ["protocol.record"]
        problem = f"protocol: no selection record for {cfg.task.name} ({shown}); choose its settings on development " \
                  f"seeds first (python -m ccil_rl.protocol.select task={cfg.task.name} budget={cfg.budget.name})"
    else:
        current, recorded = result_settings(cfg), recorded_settings(record)
        differing = sorted(k for k in set(current) | set(recorded) if current.get(k) != recorded.get(k))
        varied = [k for k in differing if k in cfg.protocol.varied]
        differing = [k for k in differing if k not in varied]
        first = differing[0] if differing else None
        problem = first and (f"{first}: {current.get(first)!r} here but {recorded.get(first)!r} in the recorded "
                             f"choice for {cfg.task.name} ({shown}); the held-out seeds run the recorded settings only")
    if differing and not cfg.protocol.allow_override:
        raise ConfigError(f"{problem} (protocol.allow_override=true runs it anyway, marked as overridden)")
    mark = {"record": str(shown), "overridden": differing or None}
    return {**mark, "varied": varied} if varied else mark
