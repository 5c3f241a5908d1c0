"""The continuity options of the dynamics model (``ccil-method`` §2): one dataclass per option, one registry.

Every quantity lives in the network's own coordinates — normalised ``(s, a)`` in, normalised residual out — so
the Lipschitz constant ``L`` and the perturbation size ``σ`` mean the same thing in every option.

Options (config name: class):
    ``none``      :class:`NoContinuity` — plain MSE.
    ``spectral``  :class:`SpectralCap` — plain MSE; after each optimiser step every layer is projected to
                  ``‖W‖₂ ≤ cap`` (:class:`~ccil_rl.modules.lipschitz.SpectralProjection`), so the network is
                  ``cap^layers``-Lipschitz (the figure ``spectral_cap_bound``).
    ``sampling``  :class:`SamplingPenalty` — ``λ · E_Δ max(‖g(x+Δ) − g(x)‖ / ‖Δ‖ − L, 0)``, Δ ~ N(0, σ²I)
                  (appendix Eq. 9).
    ``jacobian``  :class:`JacobianPenalty` — ``λ · max(‖J_g(x)‖₂ − L, 0)`` at data points, ‖J‖₂ by power
                  iteration with JVPs.
    ``slack``     :class:`Slack` — paper Eq. 3, with per-sample keep-weights w(s) ∈ (0, 1) from a
                  :class:`~ccil_rl.modules.slack.SlackNetwork`: ``E[ w·( ‖g(x) − t‖² + λ·v(x) ) ] + β·E[1 − w]``,
                  where ``t`` is the normalised residual target, ``‖·‖²`` the squared L2 norm summed over the
                  output dimensions (not averaged), ``v`` the per-sample violation of its ``penalty`` (a
                  ``SamplingPenalty``, a ``JacobianPenalty``, or none for v = 0) and β = ``cost`` per skipped
                  sample. A sample is dropped (its weight's logit pushed down) iff ``‖g(x) − t‖² + λ·v(x) > β``.
                  Reported as ``loss_dynamics = E[w·‖g(x) − t‖²]``, ``loss_lipschitz = λ·E[w·v]``,
                  ``loss_slack = β·E[1 − w]`` and ``kept_fraction``, the share of the batch with ``w > 0.5``
                  (the figure ``slack_kept_fraction``: of the training data).

A penalty's ``fraction`` is the share of each batch it is evaluated on (a random subset: an unbiased estimate of
the same mean at a fraction of the cost).

In a config an option is a node ``dynamics.continuity`` holding ``name`` (its key in :data:`CONTINUITY`) and its
dataclass fields (a nested option as a nested node): ``conf/dynamics/continuity/<name>.yaml`` selects it
(``dynamics/continuity=<name>``, or the ``dynamics=<name>`` shorthand), the field defaults come from the class
(:func:`ccil_rl.config.register_configs` stores :func:`continuity_node` of each registered class) and
:func:`make_continuity` builds the object. A node may also carry settings of *other* registered options — a task's
tuned values for its own option when another one is chosen on the command line — which are ignored; a key no
registered option has is an error.

Adding an option: a dataclass subclass of :class:`Continuity` here (its fields with defaults are its settings;
:meth:`Continuity.validate` checks their ranges), its line in :data:`CONTINUITY` and
``conf/dynamics/continuity/<name>.yaml``.
"""
from __future__ import annotations

import types
import typing
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any, ClassVar, Mapping

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from torch import nn

from ccil_rl.errors import ConfigError, check
from ccil_rl.modules.lipschitz import SpectralProjection, linear_layers, linearize_mlp, power_iteration_norm
from ccil_rl.modules.slack import SlackNetwork

if TYPE_CHECKING:
    from ccil_rl.modules.dynamics import ResidualDynamics
    from ccil_rl.objectives.dynamics import DynamicsLoss

PATH = "dynamics.continuity"


@dataclass
class FitBatch:
    """One batch as the options' loss terms see it: the residual network ``g`` and its inputs and errors in
    normalised coordinates."""

    model: ResidualDynamics
    network: nn.Module | None  # the option's own network (Continuity.make_network), e.g. the slack network
    obs: torch.Tensor  # raw observations
    x: torch.Tensor  # normalised (s, a)
    gx: torch.Tensor  # g(x)
    sq_error: torch.Tensor  # (g(x) − t)² per output dimension
    mse: torch.Tensor  # its per-sample mean over the dimensions


class Continuity:
    """A continuity option: what :class:`~ccil_rl.objectives.dynamics.DynamicsLoss` and the trainer need of it.

    Subclasses are dataclasses whose fields (all with defaults) are the option's settings. The defaults below
    are those of an option that adds nothing to plain MSE.
    """

    uses_network: ClassVar[bool] = False  # whether make_network gives the loss a trainable network of its own

    def validate(self, path: str = PATH) -> None:
        """Range checks of the settings; a one-line :class:`ConfigError` naming ``<path>.<field>``."""

    def make_network(self, model: ResidualDynamics) -> nn.Module | None:
        """The option's own trainable network for ``model`` (trained with it), or None."""
        return None

    def keep_weights(self, network: nn.Module | None, normalized_observation: torch.Tensor) -> torch.Tensor | None:
        """Per-sample keep-weights ``w(s) ∈ (0, 1)`` (shape ``[N]``), or None for an option that keeps every
        sample."""
        return None

    def terms(self, batch: FitBatch) -> dict[str, torch.Tensor]:
        """The loss terms (``loss_*``, summed by the trainer) and diagnostics of a batch."""
        return {"loss_dynamics": batch.mse.mean()}

    def projection(self, model: ResidualDynamics) -> SpectralProjection | None:
        """The hook to call after every optimiser step (``.exact()`` once after training), or None."""
        return None

    def figures(self, loss: DynamicsLoss, data: TensorDictBase) -> dict:
        """Figures the option adds to a trained model's record (``results.json``'s ``dynamics``)."""
        return {}


class LipschitzPenalty(Continuity):
    """A penalty on a per-sample Lipschitz violation ``v(x)``: ``weight · E[v]`` on a random ``fraction`` of the
    batch. Subclasses have the fields ``lipschitz``, ``weight`` and ``fraction`` and define :meth:`violation`."""

    lipschitz: float
    weight: float
    fraction: float

    def violation(self, net: nn.Module, x: torch.Tensor, gx: torch.Tensor) -> torch.Tensor:
        """Per-sample violation (shape ``[N]``) of ``net`` at the normalised inputs ``x`` (``gx = net(x)``)."""
        raise NotImplementedError

    def validate(self, path: str = PATH) -> None:
        check(self.lipschitz > 0, f"{path}.lipschitz", "a positive number", self.lipschitz)
        check(self.weight >= 0, f"{path}.weight", "a non-negative number", self.weight)
        check(0 < self.fraction <= 1, f"{path}.fraction", "a value in (0, 1]", self.fraction)

    def terms(self, batch: FitBatch) -> dict[str, torch.Tensor]:
        return {"loss_dynamics": batch.mse.mean(), **self.penalty_terms(batch)}

    def penalty_terms(self, batch: FitBatch, weights: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """``loss_lipschitz = weight · E[w·v]`` and the diagnostic ``lipschitz_violation = E[w·v]`` (w = 1 without
        ``weights``), on a random ``fraction`` of the batch."""
        x, gx = batch.x, batch.gx
        if self.fraction < 1.0:
            subset = torch.randperm(x.shape[0], device=x.device)[: max(1, round(self.fraction * x.shape[0]))]
            x, gx = x[subset], gx[subset]
            weights = None if weights is None else weights[subset]
        violation = self.violation(batch.model.net, x, gx)
        if weights is not None:
            violation = weights * violation
        return {"loss_lipschitz": self.weight * violation.mean(), "lipschitz_violation": violation.mean().detach()}


@dataclass
class NoContinuity(Continuity):
    """``none``: plain MSE."""


@dataclass
class SpectralCap(Continuity):
    """``spectral``: every layer projected to ``‖W‖₂ ≤ cap`` after each optimiser step."""

    cap: float = 2.0  # per-layer cap

    def validate(self, path: str = PATH) -> None:
        check(self.cap > 0, f"{path}.cap", "a positive number", self.cap)

    def projection(self, model: ResidualDynamics) -> SpectralProjection:
        return SpectralProjection(model.net, self.cap)

    def figures(self, loss: DynamicsLoss, data: TensorDictBase) -> dict:
        return {"spectral_cap_bound": float(self.cap) ** len(linear_layers(loss.model.net))}


@dataclass
class SamplingPenalty(LipschitzPenalty):
    """``sampling``: ``weight · E_Δ max(‖g(x+Δ) − g(x)‖ / ‖Δ‖ − lipschitz, 0)``, Δ ~ N(0, sigma²I)."""

    lipschitz: float = 2.0  # L
    weight: float = 1e-3  # λ
    sigma: float = 3e-4  # σ of the perturbations
    num_samples: int = 1  # perturbations per data point (the release uses 5; 1 is unbiased at a fifth of the cost)
    fraction: float = 1.0  # share of each batch the penalty is evaluated on

    def validate(self, path: str = PATH) -> None:
        super().validate(path)
        check(self.sigma > 0, f"{path}.sigma", "a positive number", self.sigma)
        check(self.num_samples >= 1, f"{path}.num_samples", "an integer of at least 1", self.num_samples)

    def violation(self, net: nn.Module, x: torch.Tensor, gx: torch.Tensor) -> torch.Tensor:
        """Per-sample mean hinge of finite-difference ratios around ``x``."""
        noise = self.sigma * torch.randn((self.num_samples, *x.shape), dtype=x.dtype, device=x.device)
        g_pert = net(x.unsqueeze(0) + noise)
        ratio = (g_pert - gx.unsqueeze(0)).norm(dim=-1) / noise.norm(dim=-1).clamp_min(1e-12)
        return (ratio - self.lipschitz).clamp_min(0).mean(0)


@dataclass
class JacobianPenalty(LipschitzPenalty):
    """``jacobian``: ``weight · max(‖J_g(x)‖₂ − lipschitz, 0)``, ‖J‖₂ by ``power_iterations`` steps and one
    differentiable JVP."""

    lipschitz: float = 2.0  # L
    weight: float = 1e-3  # λ
    power_iterations: int = 2
    fraction: float = 1.0  # share of each batch the penalty is evaluated on

    def validate(self, path: str = PATH) -> None:
        super().validate(path)
        check(self.power_iterations >= 0, f"{path}.power_iterations", "a non-negative integer", self.power_iterations)

    def violation(self, net: nn.Module, x: torch.Tensor, gx: torch.Tensor) -> torch.Tensor:
        _, products = linearize_mlp(net, x)
        sigma = power_iteration_norm(products, torch.randn(x.shape, dtype=x.dtype, device=x.device),
                                     iterations=self.power_iterations, differentiable=True)
        return (sigma - self.lipschitz).clamp_min(0)


@dataclass
class Slack(Continuity):
    """``slack``: paper Eq. 3 — keep-weights from a :class:`SlackNetwork`, ``cost`` β per skipped sample and
    ``penalty`` (a :class:`LipschitzPenalty`, or None / :class:`NoContinuity` for none) on the kept samples."""

    uses_network: ClassVar[bool] = True

    cost: float = 0.1  # β
    penalty: Continuity | None = field(default_factory=SamplingPenalty)

    def validate(self, path: str = PATH) -> None:
        check(self.cost >= 0, f"{path}.cost", "a non-negative number", self.cost)
        penalties = [n for n, c in CONTINUITY.items() if issubclass(c, (LipschitzPenalty, NoContinuity))]
        check(self.penalty is None or isinstance(self.penalty, (LipschitzPenalty, NoContinuity)),
              f"{path}.penalty.name", f"a per-sample Lipschitz penalty or none ({', '.join(penalties)})",
              option_name(self.penalty) if isinstance(self.penalty, Continuity) else self.penalty)
        if self.penalty is not None:
            self.penalty.validate(f"{path}.penalty")

    def make_network(self, model: ResidualDynamics) -> SlackNetwork:
        return SlackNetwork(model.obs_dim)

    def keep_weights(self, network: nn.Module | None, normalized_observation: torch.Tensor) -> torch.Tensor:
        return network(normalized_observation)

    def terms(self, batch: FitBatch) -> dict[str, torch.Tensor]:
        # paper Eq. 3: the squared L2 norm of the residual error (summed over dimensions), weighted by w
        weights = self.keep_weights(batch.network, batch.model.obs_norm(batch.obs))
        out = {
            "loss_dynamics": (weights * batch.sq_error.sum(-1)).mean(),
            "loss_slack": self.cost * (1 - weights).mean(),
            "kept_fraction": (weights > 0.5).float().mean().detach(),
        }
        if isinstance(self.penalty, LipschitzPenalty):
            out.update(self.penalty.penalty_terms(batch, weights))
        return out

    def figures(self, loss: DynamicsLoss, data: TensorDictBase) -> dict:
        return {"slack_kept_fraction": loss.kept_fraction(data)}  # share of the training transitions w(s) keeps


#: every continuity option, by its config name (``dynamics.continuity.name``)
CONTINUITY: dict[str, type[Continuity]] = {
    "none": NoContinuity,
    "spectral": SpectralCap,
    "sampling": SamplingPenalty,
    "jacobian": JacobianPenalty,
    "slack": Slack,
}

#: figures every trained model's record has whatever its option (``ccil_rl.schema.DynamicsFigures``): None unless
#: the option's :meth:`Continuity.figures` sets them
RECORDED_FIGURES = {"spectral_cap_bound": None}


def option_name(option: Continuity) -> str:
    """The registry name of an option object."""
    for name, cls in CONTINUITY.items():
        if type(option) is cls:
            return name
    raise ValueError(f"{type(option).__name__} is not registered in ccil_rl.objectives.continuity.CONTINUITY")


def continuity_node(option: Continuity | None) -> dict:
    """The config node of ``option``: ``name`` and its fields (a nested option as a nested node, None as
    ``{"name": "none"}``); :func:`make_continuity` builds the same option from it."""
    if option is None:
        return {"name": option_name(NoContinuity())}
    node: dict[str, Any] = {"name": option_name(option)}
    for f in fields(option):
        value = getattr(option, f.name)
        nested = isinstance(value, Continuity) or _is_option_field(type(option), f.name)
        node[f.name] = continuity_node(value) if nested else value
    return node


def continuity_figures(loss: DynamicsLoss, data: TensorDictBase) -> dict:
    """The figures ``loss``'s option adds to its trained model's record, over :data:`RECORDED_FIGURES`."""
    return {**RECORDED_FIGURES, **loss.continuity.figures(loss, data)}


def _settings(cls: type) -> list[str]:
    return [f.name for f in fields(cls)]


def _hint(cls: type, name: str) -> Any:
    return typing.get_type_hints(cls)[name]


def _is_option_field(cls: type, name: str) -> bool:
    hint = _hint(cls, name)
    args = typing.get_args(hint) if typing.get_origin(hint) in (typing.Union, types.UnionType) else (hint,)
    return any(isinstance(a, type) and issubclass(a, Continuity) for a in args)


def _coerce(value: Any, cls: type, name: str, path: str) -> Any:
    """``value`` as the type of field ``name`` of ``cls`` (a nested option built from its node)."""
    if _is_option_field(cls, name):
        return None if value is None else make_continuity(value, path)
    hint = _hint(cls, name)
    if hint is float:
        check(isinstance(value, (int, float)) and not isinstance(value, bool), path, "a number", value)
        return float(value)
    if hint is int:
        check(isinstance(value, int) and not isinstance(value, bool), path, "an integer", value)
        return value
    if hint in (str, bool):
        check(isinstance(value, hint), path, f"a {hint.__name__}", value)
    return value


def make_continuity(node: Mapping | DictConfig, path: str = PATH) -> Continuity:
    """The validated option a config node describes: ``CONTINUITY[node.name]`` with the node's values for its
    fields (the class's defaults for the others). Keys that are settings of other registered options are
    ignored; any other key, a wrong type or an out-of-range value is a one-line :class:`ConfigError` naming
    ``<path>.<key>``."""
    if isinstance(node, DictConfig):
        node = OmegaConf.to_container(node, resolve=True)
    names = tuple(CONTINUITY)
    check(isinstance(node, Mapping) and "name" in node, path,
          f"a continuity option node with a name (one of {names}; dynamics/continuity=<name> selects one)", node)
    check(node["name"] in CONTINUITY, f"{path}.name", f"one of {names}", node["name"])
    cls = CONTINUITY[node["name"]]
    own = _settings(cls)
    known = {"name"}.union(*(_settings(c) for c in CONTINUITY.values()))
    for key in node:
        if key not in known:
            raise ConfigError(f"{path}.{key}: not a setting of any continuity option "
                              f"({node['name']} has: {', '.join(own) or 'none'})")
    option = cls(**{k: _coerce(node[k], cls, k, f"{path}.{k}") for k in own if k in node})
    option.validate(path)
    return option


#: the continuity fields of dynamics configs recorded before options were nodes (``continuity: <name>`` beside
#: them; ``results.json`` files and run directories of that time), by the option setting each one became
FLAT_FIELDS = {"lipschitz": "lipschitz", "weight": "penalty_weight", "sigma": "sampling_sigma",
               "num_samples": "num_samples", "power_iterations": "power_iterations", "fraction": "penalty_fraction",
               "cap": "spectral_cap", "cost": "slack_cost", "penalty": "slack_penalty"}


def flat_node(flat: Mapping, name: str | None = None) -> dict:
    """The node of the option (``name``, default ``flat["continuity"]``) a flat dynamics config recorded; a
    setting the record lacks takes the option's default."""
    name = flat["continuity"] if name is None else name
    cls = CONTINUITY[name]
    node: dict[str, Any] = {"name": name}
    for setting in _settings(cls):
        if _is_option_field(cls, setting):  # the slack's penalty, named by slack_penalty
            node[setting] = flat_node(flat, flat.get(FLAT_FIELDS[setting], "sampling"))
        elif FLAT_FIELDS.get(setting) in flat:
            node[setting] = flat[FLAT_FIELDS[setting]]
    return continuity_node(make_continuity(node))


def unflatten_dynamics(dynamics: Mapping) -> dict:
    """A dynamics config in the node layout: one recorded with flat continuity fields gets them replaced by
    ``continuity``'s node (:func:`flat_node`); any other comes back as it is."""
    dynamics = dict(dynamics)
    if not isinstance(dynamics.get("continuity"), str):
        return dynamics
    node = flat_node(dynamics)
    return {**{k: v for k, v in dynamics.items() if k not in FLAT_FIELDS.values()}, "continuity": node}
