"""The static stability check of the design catalog: does a design stand, and can its hand-made gait keep it
supported while it walks?

Standing: the polygon spanned by its feet (at home, ``support.foot_home``) and wheel contacts must hold the
projected centre of mass at least ``MIN_MARGIN`` inside its edge. Walking: its gait plan
(``gait_plan.plan_gait``) alternates two groups of legs; with one group in swing, the other group's feet (over the
whole stance stroke) and the wheels must hold the centre of mass too, at least ``MIN_MARGIN`` inside (a
*statically* stable gait) or at most ``DYNAMIC_TOLERANCE`` outside (a *dynamically* balanced one, such as a trot on
two diagonal feet), or, for a five-legged gait, on two feet across the body that the stroke carries over the centre
of mass (``gait_plan.vaults``). A design is accepted when both hold; otherwise the report says why it cannot walk.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from modbot.design.design import Design
from modbot.design.gait_plan import DYNAMIC_TOLERANCE, MIN_MARGIN, plan_gait
from modbot.design.support import Contact, centre_of_mass, contacts


@dataclass(frozen=True)
class StabilityReport:
    design: str
    family: str
    balance: str  # static | dynamic (how the gait stays up); meaningless when not accepted
    accepted: bool
    standing_margin: float  # m, positive inside the support polygon
    phase_margins: tuple[float, ...]  # m, worst over the stroke with each leg group in stance
    centre_of_mass: tuple[float, float]  # body-frame xy, m
    contacts: tuple[Contact, ...]
    groups: tuple[tuple[int, ...], tuple[int, ...]]
    hip_offsets: dict[int, float]
    reason: str
    phase_vaults: tuple[bool, ...] = ()  # per group: a two-foot line across the body the stroke carries over the CoM
    stroke_m: float = 0.15  # the stance stroke the swing-phase margins are judged over

    def to_dict(self) -> dict:
        return {"design": self.design, "family": self.family, "balance": self.balance, "accepted": self.accepted,
                "standing_margin_m": round(self.standing_margin, 4),
                "phase_margins_m": [round(m, 4) for m in self.phase_margins],
                "min_margin_m": MIN_MARGIN, "dynamic_tolerance_m": DYNAMIC_TOLERANCE,
                "centre_of_mass_m": [round(v, 4) for v in self.centre_of_mass],
                "contacts": [{"port": c.port, "kind": c.kind, "xy_m": [round(v, 4) for v in c.xy]}
                             for c in self.contacts],
                "groups": [list(g) for g in self.groups],
                "hip_offsets_deg": {str(p): round(math.degrees(a)) for p, a in self.hip_offsets.items()},
                "phase_vaults": list(self.phase_vaults), "stroke_m": self.stroke_m,
                "reason": self.reason}

    def summary(self) -> str:
        """One line: the verdict, the margin and the family (the studio's readout)."""
        if not self.accepted:
            return f"cannot walk: {self.reason}"
        worst = min(self.phase_margins, default=self.standing_margin)
        vaulting = [g for g, v in zip(self.groups, self.phase_vaults) if v]
        vault = f", vaulting over legs {'+'.join(map(str, vaulting[0]))}" if vaulting else ""
        return (f"walks: standing margin {self.standing_margin * 100:.1f} cm; gait {self.family} "
                f"({self.balance}ally balanced, worst swing-phase margin {worst * 100:+.1f} cm{vault})")


def check_design(design: Design) -> StabilityReport:
    plan = plan_gait(design)
    com = centre_of_mass(design, plan.hip_offsets)
    return StabilityReport(
        design=design.to_string(), family=plan.family, balance=plan.balance if plan.walks else "none",
        accepted=plan.walks, standing_margin=plan.standing_margin, phase_margins=plan.phase_margins,
        centre_of_mass=(float(com[0]), float(com[1])), contacts=tuple(contacts(design, plan.hip_offsets)),
        groups=plan.groups, hip_offsets=dict(plan.hip_offsets), reason=plan.reason,
        phase_vaults=plan.phase_vaults, stroke_m=plan.judged_stroke)


def format_report(report: StabilityReport) -> str:
    """The ``modbot designs --check`` printout."""
    lines = [f"design {report.design}: {'ACCEPTED' if report.accepted else 'REJECTED'} — {report.summary()}",
             f"  centre of mass (body frame, projected): x {report.centre_of_mass[0]:+.3f} m, "
             f"y {report.centre_of_mass[1]:+.3f} m",
             f"  standing support margin: {report.standing_margin * 100:+.1f} cm "
             f"(needed: {MIN_MARGIN * 100:.0f} cm inside the polygon of the contacts)",
             "  contacts:"]
    for c in report.contacts:
        turn = report.hip_offsets.get(c.port, 0.0)
        extra = f", hip turned {math.degrees(turn):+.0f}°" if turn else ""
        lines.append(f"    port {c.port} {c.kind:<5} at x {c.xy[0]:+.3f} m, y {c.xy[1]:+.3f} m{extra}")
    if report.phase_margins:
        stroke = report.stroke_m
        for i, (group, margin) in enumerate(zip(report.groups, report.phase_margins)):
            stance = "+".join(map(str, group)) or "none"
            vault = (", a line across the body that the stroke carries over the centre of mass (vaulting)"
                     if i < len(report.phase_vaults) and report.phase_vaults[i] else "")
            lines.append(f"  legs {stance} in stance (others swinging): worst margin {margin * 100:+.1f} cm "
                         f"over the {stroke * 100:.1f} cm stroke{vault}")
        lines.append(f"  swing phases need ≥ {MIN_MARGIN * 100:.0f} cm (static) or ≥ "
                     f"{-DYNAMIC_TOLERANCE * 100:.0f} cm (dynamic, e.g. a trot's diagonal support line), or a "
                     f"five-legged gait's vaulting pair")
    lines.append(f"  gait family: {report.family}" + (f" ({report.reason})" if report.accepted else ""))
    return "\n".join(lines)
