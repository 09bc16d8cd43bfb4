"""A sweep's decision rule: what would make an arm replace the reference (the first arm), written in the sweep file
before any trial runs and applied by the report to the trials, so the decision is read off, not argued after.

An arm is adopted when, over every planned seed, the seed-paired difference arm − reference in the mean of the
``gain`` figures is above zero at 95 % (``stats.paired``'s "better"), and no ``guard`` figure's paired interval lies
wholly below ``guard_floor`` (the arm may not be worse there, beyond doubt, by more than that margin). Until every
seed of both arms has finished, the decision is "pending".

In a sweep file (each figure's name as the report spells it, ``modbot.sweep.figures``)::

    decide:
      gain:
        - unseen designs, seen terrains, 10 cm
        - unseen designs, unseen terrains, 10 cm
      guard:
        - seen designs, seen terrains, 2 cm
        - unseen designs, seen terrains, 2 cm
      guard_floor: -0.2
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from modbot.sweep.stats import paired

ADOPT, KEEP, PENDING = "adopt", "keep the reference", "pending"


class DecisionRule(BaseModel):
    model_config = ConfigDict(extra="forbid")

    gain: list[str] = Field(min_length=1, description="figures whose mean an arm must raise: the seed-paired "
                            "difference arm − reference in their mean must be above zero at 95 %")
    guard: list[str] = Field(default_factory=list, description="figures the arm may not clearly lose on: no one's "
                             "seed-paired 95 % interval may lie wholly below guard_floor")
    guard_floor: float = Field(-0.2, le=0, description="the margin of the guard figures: an arm whose paired interval "
                               "on one of them ends below it is worse there beyond doubt (in that figure's unit: m "
                               "for distances)")

    def unknown_figures(self, known: Sequence[str]) -> list[str]:
        known = set(known)
        return [name for name in self.gain + self.guard if name not in known]


def gain_values(rule: DecisionRule, by_seed: Mapping[int, Mapping[str, float]]) -> dict[int, float]:
    """{seed: mean of the gain figures} over the seeds that have all of them."""
    return {seed: float(np.mean([values[n] for n in rule.gain])) for seed, values in by_seed.items()
            if all(n in values for n in rule.gain)}


def decide(rule: DecisionRule, arm: Mapping[int, Mapping[str, float]],
           reference: Mapping[int, Mapping[str, float]], planned_seeds: Sequence[int]) -> dict:
    """Apply ``rule`` to one arm: ``arm`` and ``reference`` map seed -> {figure: value}. -> ``gain`` (the paired
    difference in the gain figures' mean, as ``stats.paired`` gives it), ``guards`` ({figure: paired difference}),
    ``failed_guards`` (the figures whose whole interval is below the floor, or that have no interval yet),
    ``seeds`` (those both arms have finished) and ``decision``: adopt, keep the reference, or pending."""
    gain = paired(gain_values(rule, arm), gain_values(rule, reference))
    guards = {name: paired({s: v[name] for s, v in arm.items() if name in v},
                           {s: v[name] for s, v in reference.items() if name in v}) for name in rule.guard}
    failed = [name for name, g in guards.items() if g["ci"] is None or g["ci"][1] < rule.guard_floor]
    seeds = sorted(set(arm) & set(reference))
    if not set(planned_seeds) <= set(seeds):
        decision = PENDING
    else:
        decision = ADOPT if gain["verdict"] == "better" and not failed else KEEP
    return {"gain": gain, "guards": guards, "failed_guards": failed, "seeds": seeds,
            "planned_seeds": list(planned_seeds), "decision": decision}


def explain(arm: str, reference: str, result: dict, rule: DecisionRule) -> str:
    """One line for reports: the decision and the figures it rests on."""
    g = result["gain"]
    shown = "–" if g["mean"] is None else f"{g['mean']:+.2f}"
    interval = "no interval" if g["ci"] is None else f"[{g['ci'][0]:+.2f}, {g['ci'][1]:+.2f}]"
    head = (f"{arm}: {result['decision']}" if result["decision"] != PENDING else
            f"{arm}: pending ({len(result['seeds'])} of {len(result['planned_seeds'])} seeds finished)")
    lines = [f"{head}; gain in the mean of {len(rule.gain)} figure(s), {arm} − {reference}: {shown} {interval}, "
             f"{g['verdict']}"]
    guards = result["guards"]
    if rule.guard and any(d["ci"] is None for d in guards.values()):
        lines.append("guards: no interval yet (under two paired seeds)")
    elif rule.guard:
        lowest = min(guards, key=lambda name: guards[name]["ci"][1])
        lines.append(f"guards (no interval wholly below {rule.guard_floor:+.2f}): "
                     + ("all hold" if not result["failed_guards"] else
                        f"{len(result['failed_guards'])} of {len(rule.guard)} fail")
                     + f", lowest upper end {guards[lowest]['ci'][1]:+.2f} ({lowest})")
    return "; ".join(lines)
