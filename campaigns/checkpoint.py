"""Shared-prefix checkpoints for campaigns: when the sampled parameters act only after some time, every run of a
variant is identical up to then, so that prefix is run once and each run starts from its checkpoint.

:func:`plan_checkpoint` decides, in the parent, before any run (from what the FMUs declare, through
:func:`orchestrator.declared_acts_from`; nothing here knows a model):

* which parameters are set after the restore: the sampled (or swept) ones. Each must be ``tunable``; and either
  its FMU declares the time it acts from (then the checkpoint time is the last grid time before the earliest
  such time over the variants) or the user gives the time (``--checkpoint-time``, taking responsibility; a
  declared time is still enforced);
* otherwise there is no checkpoint: the reason is returned (and a one-line :class:`CampaignError` when the user
  asked for a time).

The workers (:class:`campaigns.worker.Runner`) save one checkpoint per variant (per distinct set of the other
values) the first time they need it, keep it, and start every later run of that variant from it, in the FMU
instances that ran the previous one (a state set, no instantiation, no initialization). Results are
bit-identical to runs from the start (``tests/integration/test_checkpoint_campaign.py``); the journal, the table
and resume do not change.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from orchestrator import (
    CosimError,
    Grid,
    SaveAt,
    ValidationError,
    check_supported,
    declared_acts_from,
    last_step_before,
    load_ssp,
    make_grid,
    parameter_layers,
)

from .errors import CampaignError


@dataclass(frozen=True)
class CheckpointChoice:
    """What the user asked (``--no-checkpoint``, ``--checkpoint-time``): on where derivable by default."""

    enabled: bool = True
    time: float | None = None


AUTO = CheckpointChoice()  # the default: a checkpoint where the FMUs' declarations allow one


@dataclass(frozen=True)
class CheckpointPlan:
    """What every worker of a campaign does: save at ``time`` [s], set ``late`` after each restore."""

    time: float
    late: tuple[str, ...]
    trusted: bool = False


def _effective(system, values: Mapping[str, object]) -> dict[str, object]:
    """``"comp.var" -> value`` of a run setting ``values`` (text or numbers) on top of the SSP."""
    try:
        assigned = system.resolve_parameters(parameter_layers(system.root, (), dict(values)))
    except ValidationError as exc:
        raise CampaignError("; ".join(exc.problems)) from None
    out = {f"{c.name}.{v.name}": v.start for c in system.components for v in c.fmu.variables.values()}
    out.update({f"{c}.{v}": a.value for (c, v), a in assigned.items()})
    return out


def plan_checkpoint(
    system,
    grid: Grid,
    late: Sequence[str],
    groups: Sequence[Mapping[str, object]],
    choice: CheckpointChoice = AUTO,
) -> tuple[CheckpointPlan | None, str]:
    """The checkpoint of a campaign, or None; and one line saying which, or why none.

    ``late``: the parameters that differ between runs of one group; ``groups``: every distinct set of the other
    values a run sets (fixed and variant values, one per variant). Raises :class:`CampaignError` (one line) only
    when ``choice.time`` is given and cannot be honoured.
    """
    explicit = choice.time is not None
    if not choice.enabled:
        return None, "no checkpoint (--no-checkpoint)"

    def refuse(reason: str) -> tuple[None, str]:
        if explicit:
            raise CampaignError(f"--checkpoint-time {choice.time:g}: {reason}")
        return None, f"no checkpoint: {reason}"

    if not late:
        return refuse("no parameter varies between the runs of a variant")
    try:
        check_supported(system)
    except CosimError as exc:
        return refuse(str(exc).removeprefix("checkpoint: "))
    declared = declared_acts_from(system)
    for name in late:
        comp, _, var = name.partition(".")
        variability = system.component(comp).fmu.variables[var].variability
        if variability != "tunable":
            return refuse(f"{name} varies and is not tunable ({variability}): it may act from the start")
        if not explicit and name not in declared:
            return refuse(
                f"{name} varies and its FMU does not declare from when it acts; --checkpoint-time SECONDS takes "
                "that responsibility"
            )
    when, source = _earliest(system, late, groups, declared)
    if explicit:
        try:
            k = SaveAt(choice.time, trusted=True).step(grid)
        except CosimError as exc:
            raise CampaignError(str(exc)) from None
        if when is not None and k > last_step_before(grid, when):
            raise CampaignError(
                f"--checkpoint-time {choice.time:g} s is not before {when:g} s, from when {source}"
            )
    else:
        k = last_step_before(grid, when)
        if k < 1:
            return refuse(f"{when:g} s, from when {source}, is the start of the run")
    t = grid.time(k)
    groups_text = f"{len(groups)} prefix{'es' if len(groups) > 1 else ''}"
    return CheckpointPlan(t, tuple(late), explicit), (
        f"checkpoint at {t:g} s of {grid.stop:g} s ({groups_text}; {', '.join(late)} set after it)"
    )


def _earliest(system, late, groups, declared) -> tuple[float | None, str]:
    """The earliest time any declared ``late`` parameter acts from, over the groups, and which does."""
    when, source = None, ""
    for g in groups:
        values = _effective(system, g)
        for name in late:
            src = declared.get(name)
            if src is None:
                continue
            if src in late:
                raise CampaignError(f"{src} varies: {name} would act from another time in each run; no checkpoint")
            t = float(values[src])
            if when is None or t < when:
                when, source = t, f"{name} acts ({src})"
    return when, source


def group_key(params: Mapping[str, object], plan: CheckpointPlan) -> tuple:
    """The values a run shares with the other runs of its checkpoint (every value not in ``plan.late``)."""
    return tuple(sorted((k, str(v)) for k, v in params.items() if k not in plan.late))


def checkpoint_for(
    ssp,
    parameter_sets: Sequence,
    late: Sequence[str],
    groups: Sequence[Mapping[str, object]],
    stop_time: float | None,
    step: float | None,
    choice: CheckpointChoice = AUTO,
) -> tuple[CheckpointPlan | None, str]:
    """:func:`plan_checkpoint` for the SSP ``ssp`` loaded with ``parameter_sets`` (as the loader takes them:
    :func:`campaigns.worker.load_sets`) on the runs' time grid."""
    if not choice.enabled:
        return None, "no checkpoint (--no-checkpoint)"
    with load_ssp(ssp, parameter_sets=list(parameter_sets)) as system:
        exp = system.experiment
        grid = make_grid(
            exp.start or 0.0, stop_time if stop_time is not None else exp.stop, step if step is not None else exp.step,
            None,
        )  # fmt: skip
        return plan_checkpoint(system, grid, late, groups, choice)
