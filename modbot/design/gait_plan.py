"""Which hand-made gait a design gets, and why: the plan the baseline controller follows and the stability check
reports.

Every gait here alternates two groups of legs half a cycle apart, each in stance for half of a cycle and in swing
for the other half as the paper's tripod does, or, on some legs+wheels designs, in stance for longer (``duty``) so
that the groups' stances overlap; wheels never lift, so they are support throughout, and they drive. A plan fixes
the groups and where each foot stands (its hip turned from radial); the support each group leaves while the other
swings must hold the centre of mass through a half-and-half stance stroke (feet from ``stroke/2`` ahead to
``stroke/2`` behind home, ``_judged_stroke``).

Families, chosen from the design:

- ``tripod``: six legs, ports 1, 3, 5 against 2, 4, 6 (the paper's baseline, unchanged).
- ``legs+wheels``: legs and wheels where the tripod's port grouping already leaves a supporting polygon in both
  halves (the shipped four-leg/two-wheel designs): the tripod as before, wheels driving at its ground speed.
- ``pentapod`` (five legs): with both middle legs, radial feet and the middle pair against the other three: the
  body vaults over the pair's line across it (see below). With a middle leg missing, the search below, with a
  shorter, higher stride (``PENTAPOD_PERIOD``, ``PENTAPOD_LIFT``).
- ``trot`` (four legs), ``legs+wheels`` (other mixes): the two groups and hip turns
  that keep the centre of mass best supported, found by search. A four-legged trot stands on two diagonal
  feet at a time: the support is a line, and the body stays up because the swinging pair lands within half a
  cycle (a dynamically balanced gait, as real trotting quadrupeds). Such a gait is accepted when that line passes
  within ``DYNAMIC_TOLERANCE`` of the centre of mass over the whole stroke. Two feet on a line *across* the body
  (within 30° of the y axis, the centre of mass between them) are accepted too when the stroke carries the line
  over the centre of mass (``vaults``): the body then tips only forward or back, as a walker vaults over its
  stance foot, and the other group's feet land ahead of and behind it; it cannot roll over sideways.
- ``drive``: wheels only, differential drive.
- ``none``: the design cannot walk; ``reason`` says why (it cannot stand, or no grouping of its legs keeps it
  supported while half of them swing).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from modbot.design.design import Design
from modbot.design.support import centre_of_mass, foot_home, support_margin, wheel_contact

MIN_MARGIN = 0.03  # m: static support margin a standing robot and a statically stable gait must keep
# m: how far a dynamically balanced gait's support may leave the centre of mass. First chosen as 6 cm from single
# episodes of 95 random designs with no limit (all inside it reached 3.6 m, the nearest past it fell short or
# flipped); measured again on all 728 designs with the torque-speed actuators, the seven accepted designs between
# 5.7 and 6 cm (llwnnl, lnnwll, lnwlln, lwnnwn, nwnnwl, nlwwwn, nwwwln) all missed 3 m (-1.1 to 2.9 m); lnwlln then
# finds another split inside it (docs/gaits.md).
DYNAMIC_TOLERANCE = 0.057
SPEED = 0.30  # m/s: the tripod's ground speed (``TripodConfig.speed``; a test keeps the two equal)
PERIOD = 1.0  # s: the tripod's cycle (``TripodConfig.period``)
STROKE = SPEED * PERIOD / 2  # m: how far a stance foot travels back relative to the body
HIP_OFFSETS = tuple(math.radians(a) for a in (-30, 0, 30))  # leaves ±30° of the hip's ±60° for the stroke
FINE_HIP_OFFSETS = tuple(math.radians(a) for a in range(-40, 41, 10))  # ±40° leaves ±20°: the stroke needs ±16°
TRIPOD_GROUPS = ((1, 3, 5), (2, 4, 6))
# A pentapod without one middle leg stands on feet turned toward the x axis, so its stroke is partly radial and the
# shoulder and knee, on their torque-speed lines, must move fast: a shorter cycle (a 10.5 cm stroke) and a higher
# lift measured 3.5 m where the tripod's timing gave 2.5 m (docs/gaits.md).
PENTAPOD_PERIOD = 0.7  # s
PENTAPOD_LIFT = 0.10  # m
PENTAPOD_SETTINGS = (("period", PENTAPOD_PERIOD), ("lift", PENTAPOD_LIFT))
# Legs and wheels where the wheels alone cannot hold the centre of mass: the feet press 1 cm below the wheels'
# contact height in stance, so that the legs, not the wheels, carry the weight: a wheel's drive, on its torque-speed
# line, has little torque left at the gait's 0.30 m/s (2.9 of 3.1 rad/s), and feet that barely touch slip
# (six-limb designs with rear wheels: 4.2-4.5 m -> 4.6-4.8 m). Where the wheels hold it, they carry the robot as
# in differential drive, and so they do in the tripod's groups with fewer legs than wheels, where pressing the feet
# lifts the wheels (lwwwwl, two legs and four wheels: 4.85 -> 4.5 m): nominal stance there.
DEEP_STANCE = (("stance_depth", 0.01),)
# Legs and wheels on a searched split (one to three legs, often on one side) push the body around: a stronger
# heading loop (gain 3 /s, up to 1.5 rad/s) keeps it on course (docs/gaits.md).
STRONG_HEADING = (("yaw_gain", 3.0), ("max_turn", 1.5))
# ... and with one or two legs, a group that swings for half the cycle leaves the robot on one or two legs and wheels
# that, on their torque-speed line, cannot push at the gait's speed: it stalls or tips. Overlapping stances
# (each foot down most of the cycle, so one group swings while the other stands in the middle of its stroke) at
# 0.27 m/s with an 8 cm lift and feet at the wheels' height walked all twelve designs that missed 3 m with the
# half-and-half gait (all with two wheels). Where more legs or wheels stay down it walked less far (llllwn 4.3 ->
# 2.6 m, wwnwll 4.5 -> 2.2 m): there the half-and-half gait stays. Down 75 % of the cycle rather than 80 %: over 20
# starts of each of the 52 two-leg designs (two start seeds) 2 missed the target instead of 5, and they went
# 0.14 m further on average (docs/gaits.md).
OVERLAPPING_STANCE = (("duty", 0.75), ("speed", 0.27), ("lift", 0.08))
# A single leg beside one or two wheels: its swing leaves the robot on the wheels alone, and at 80 % down it tipped
# over in one of ten starts on two of the four such designs (wnnwln, nlwnnw). A shorter, lower swing (85 % down,
# 6 cm) walked all four in all ten starts (lowest 3.4 m). On two-leg designs the same setting stalls 13 of 52; it
# serves the two whose feet and wheels stand on the narrowest support (nllnww, wwnlln: 7.8 cm of standing margin,
# the next 10.1 cm), which tipped over in 1-4 of ten starts with any longer swing and in none with it.
SHORT_SWING = (("duty", 0.85), ("speed", 0.27), ("lift", 0.06))
NARROW_STANCE_M = 0.09  # a two-leg design's standing margin under which it swings as a one-leg design
SLIGHT_OVERLAP = (("duty", 0.6),)
MIDDLE_PORTS = (2, 5)
VAULT_ANGLE = math.radians(30)  # how far from the y axis a two-foot support line may run and still count as across
FAMILIES = ("tripod", "legs+wheels", "trot", "pentapod", "drive", "none")


@dataclass(frozen=True)
class GaitPlan:
    """``groups``: the two leg groups (ports) that alternate, the first in stance over the first half of a cycle;
    ``hip_offsets``: per leg port, the hip turn of its home foot (rad, counter-clockwise from radial);
    ``phase_margins``: the worst support margin (m) over the stroke while each group is the one in stance;
    ``standing_margin``: all feet and wheels down at home."""

    design: str
    family: str
    groups: tuple[tuple[int, ...], tuple[int, ...]]
    hip_offsets: dict[int, float] = field(default_factory=dict)
    standing_margin: float = 0.0
    phase_margins: tuple[float, ...] = ()
    reason: str = ""
    # Per group: whether its stance is a two-foot line across the body that the stroke carries over the centre of
    # mass (``vaults``), accepted whatever its margin.
    phase_vaults: tuple[bool, ...] = ()
    # ``TripodConfig`` fields this gait sets where the tripod's defaults do not serve it, e.g. a pentapod's shorter
    # cycle (``period``, s) and higher ``lift`` (m); a caller's own config fields win over these.
    settings: tuple[tuple[str, float], ...] = ()

    @property
    def period(self) -> float | None:
        return dict(self.settings).get("period")

    @property
    def lift(self) -> float | None:
        return dict(self.settings).get("lift")

    @property
    def stroke(self) -> float:
        """How far a stance foot travels back relative to the body over a stance (m)."""
        return _stroke(self.settings)

    @property
    def judged_stroke(self) -> float:
        """The stroke (m) the check holds the gait's support to (``_judged_stroke``)."""
        return _judged_stroke(self.settings)

    @property
    def walks(self) -> bool:
        return self.family != "none"

    @property
    def balance(self) -> str:
        """``static`` when the support polygon holds the centre of mass at every instant, else ``dynamic``."""
        worst = min(self.phase_margins, default=self.standing_margin)
        return "static" if worst >= MIN_MARGIN else "dynamic"

    def phase_ok(self, i: int) -> bool:
        """Whether group ``i``'s stance keeps the robot up: within the dynamic tolerance, or vaulting."""
        return self.phase_margins[i] >= -DYNAMIC_TOLERANCE or (i < len(self.phase_vaults) and self.phase_vaults[i])

    def phase_offset(self, port: int) -> float:
        """Where in the cycle a leg's stance starts: 0 for the first group, ½ for the second."""
        return 0.0 if port in self.groups[0] else 0.5


def _stroke(settings: tuple[tuple[str, float], ...], duty: float | None = None) -> float:
    """The stance stroke (m) of a gait with these ``TripodConfig`` settings: ground speed × the time in stance
    (``duty`` × period; ``duty`` given here replaces the settings' own)."""
    given = dict(settings)
    return given.get("speed", SPEED) * given.get("period", PERIOD) * (duty or given.get("duty", 0.5))


def _judged_stroke(settings: tuple[tuple[str, float], ...]) -> float:
    """The stroke (m) the check holds a gait to: that of the same gait with half-and-half stances, whatever its
    duty. With overlapping stances a group stands alone only while the other swings, over ``(1 - duty) × period``
    of ground travel, but the dynamic tolerance was measured on half-and-half gaits: a design is accepted on that
    evidence, not on a gentler figure."""
    return _stroke(settings, duty=0.5)


def _stance_points(legs: list[int], offsets: dict[int, float], wheels: np.ndarray, shift: float) -> np.ndarray:
    feet = [foot_home(p, offsets.get(p, 0.0))[:2] + (shift, 0.0) for p in legs]
    return np.array(feet + list(wheels)).reshape(-1, 2)


def phase_margin(stance_legs: list[int], offsets: dict[int, float], wheels: np.ndarray, com: np.ndarray,
                 stroke: float = STROKE) -> float:
    """Worst support margin while ``stance_legs`` (and every wheel) carry the robot, over their stroke (feet from
    ahead of to behind home). The margin of a fixed point in a polygon that translates along a line is concave in
    the translation (a signed distance to a convex set is convex), so the worst is at one end of the stroke."""
    if not stance_legs and len(wheels) == 0:
        return -math.inf
    return min(support_margin(_stance_points(stance_legs, offsets, wheels, s), com) for s in (stroke / 2, -stroke / 2))


def vaults(stance_legs: list[int], offsets: dict[int, float], wheels: np.ndarray, com: np.ndarray,
           stroke: float = STROKE) -> bool:
    """Whether two feet alone (no wheels) carry the robot on a line across the body (within ``VAULT_ANGLE`` of
    the y axis) with the centre of mass between them (``MIN_MARGIN`` from either end, along the line) and the
    stroke carries the line from ahead of the centre of mass to behind it: the body tips forward or back only, over
    a support as wide as the robot, and vaults over it as the stance goes on."""
    if len(stance_legs) != 2 or len(wheels):
        return False
    a, b = (foot_home(p, offsets.get(p, 0.0))[:2] for p in stance_legs)
    d = b - a
    length = float(np.hypot(*d))
    if abs(d[0]) > abs(d[1]) * math.tan(VAULT_ANGLE):
        return False
    along = float((com - a) @ d) / length
    if not MIN_MARGIN <= along <= length - MIN_MARGIN:
        return False
    x_line = a[0] + d[0] * (com[1] - a[1]) / d[1]  # where the line crosses the centre of mass's y
    return bool(abs(x_line - com[0]) <= stroke / 2)


def _standing(legs: list[int], offsets: dict[int, float], wheels: np.ndarray, com: np.ndarray) -> float:
    return support_margin(_stance_points(legs, offsets, wheels, 0.0), com)


def _partitions(legs: list[int]):
    """Every split of the legs into two groups (the first holding the lowest port), the empty group included."""
    first, rest = legs[0], legs[1:]
    for mask in range(2 ** len(rest)):
        a = (first, *(p for i, p in enumerate(rest) if mask >> i & 1))
        yield a, tuple(p for p in legs if p not in a)


def _finish(design: Design, family: str, groups, offsets: dict[int, float], reason: str,
            settings: tuple[tuple[str, float], ...] = (), vaulting: bool = False) -> GaitPlan:
    legs = [n.port for n in design.modules if n.type == "leg"]
    wheels = np.array([wheel_contact(n.port) for n in design.modules if n.type == "wheel"]).reshape(-1, 2)
    com = centre_of_mass(design, offsets)
    standing = _standing(legs, offsets, wheels, com)
    stroke = _judged_stroke(settings)
    margins = tuple(phase_margin(list(g), offsets, wheels, com, stroke) for g in groups) if legs else ()
    vaulted = tuple(vaulting and vaults(list(g), offsets, wheels, com, stroke) for g in groups) if legs else ()
    return GaitPlan(design.to_string(), family, groups, offsets, standing, margins, reason, vaulted, settings)


@lru_cache(maxsize=1024)
def _plan(letters: str) -> GaitPlan:
    design = Design.from_string(letters)
    legs = [n.port for n in design.modules if n.type == "leg"]
    wheel_ports = [n.port for n in design.modules if n.type == "wheel"]
    wheels = np.array([wheel_contact(p) for p in wheel_ports]).reshape(-1, 2)
    com0 = centre_of_mass(design)

    if not legs:
        plan = _finish(design, "drive", ((), ()), {}, "wheels only: differential drive")
        if plan.standing_margin < MIN_MARGIN:
            return _cannot(plan, _why_cannot_stand(plan, len(wheel_ports)))
        return plan

    tripod = tuple(tuple(p for p in g if p in legs) for g in TRIPOD_GROUPS)
    if len(legs) == 6:
        return _finish(design, "tripod", tripod, {}, "six legs: alternating tripod")
    if wheel_ports:
        wheels_carry = len(wheel_ports) >= 3 and support_margin(wheels, com0) >= MIN_MARGIN
        stance = () if wheels_carry else DEEP_STANCE
        # In the tripod's groups the deeper stance is for legs that carry the robot: as many legs as wheels or more.
        tripod_stance = stance if len(legs) >= len(wheel_ports) else ()
        # Three legs on one side, three wheels on the other: in each group one side's leg swings beside the far
        # side's wheels, so a slight stance overlap keeps the other legs down while it does. It lifted lllwww past
        # the target (lowest of 10 episodes 4.44 -> 4.52 m) and wwwlll (-> 4.56 m); on the other three-leg,
        # three-wheel designs it lowered some (lwlwwl to 4.495 m in one of 10 episodes), so it stays with these
        # two (docs/gaits.md).
        one_side = len(legs) == 3 and len(wheel_ports) == 3 and (set(legs) <= {1, 2, 3} or set(legs) <= {4, 5, 6})
        timing = SLIGHT_OVERLAP if one_side else ()
        plan = _finish(design, "legs+wheels", tripod, {}, "", (*tripod_stance, *timing))
        if min(plan.phase_margins) >= MIN_MARGIN and plan.standing_margin >= MIN_MARGIN:
            return _with_reason(plan, "legs in the tripod's port groups, wheels driving")

    if len(legs) == 5 and not wheel_ports and all(p in legs for p in MIDDLE_PORTS):
        groups = tuple(sorted((MIDDLE_PORTS, tuple(p for p in legs if p not in MIDDLE_PORTS))))
        plan = _finish(design, "pentapod", groups, {}, "", vaulting=True)
        if _acceptable(plan):
            return _with_reason(plan, f"5 legs, radial, the middle pair vaulting: "
                                      f"{' / '.join(_groups_text((g,)) for g in groups)}")
    # The search ranks on the tripod's stroke; the plan's margins are then those of its own settings.
    overlapping = False
    if not wheel_ports:
        settings = PENTAPOD_SETTINGS if len(legs) == 5 else ()
    else:
        if len(legs) == 1 and len(wheel_ports) <= 2:
            timing = SHORT_SWING
        elif len(legs) <= 2 and len(wheel_ports) <= 2:  # a swing leaves it on three contacts or fewer
            timing, overlapping = OVERLAPPING_STANCE, True
        elif stance:
            # The other searched splits with pressed feet, a slight overlap (duty 0.6): over all 728 designs it
            # lifted lnwlln past 3 m (2.93 -> 3.29 m) and moved the others by +0.06 m on average, none below
            # target (docs/gaits.md).
            timing = (*stance, *SLIGHT_OVERLAP)
        else:
            timing = ()
        settings = (*timing, *STRONG_HEADING)

    # Search: the two groups and hip turns that make the best gait (see ``_rank``), then the smallest hip turns.
    phase_cache: dict = {}

    def phase(group: tuple[int, ...], turns: tuple[float, ...]) -> float:
        key = (group, turns)
        if key not in phase_cache:
            phase_cache[key] = phase_margin(list(group), dict(zip(group, turns)), wheels, com0)
        return phase_cache[key]

    standing_cache: dict = {}

    def standing(combo: tuple[float, ...], offsets: dict[int, float]) -> float:
        if combo not in standing_cache:
            standing_cache[combo] = _standing(legs, offsets, wheels, com0)
        return standing_cache[combo]

    def rank(a: tuple[int, ...], b: tuple[int, ...], combo: tuple[float, ...]) -> tuple:
        offsets = dict(zip(legs, combo))
        worst = min(phase(g, tuple(offsets[p] for p in g)) for g in (a, b))
        return (*_rank(worst, lambda: standing(combo, offsets)), -round(sum(abs(x) for x in combo), 6))

    per_split = []
    for a, b in _partitions(legs):
        per_split.append(max(((rank(a, b, combo), (a, b), combo)
                              for combo in itertools.product(HIP_OFFSETS, repeat=len(legs))), key=_first))
    family = "legs+wheels" if wheel_ports else {4: "trot", 5: "pentapod"}.get(len(legs), "trot")

    def finish(entry: tuple) -> GaitPlan:
        _, groups, combo = entry
        return _finish(design, family, groups, {p: a for p, a in zip(legs, combo) if a != 0.0}, "")

    plan = finish(max(per_split, key=_first))  # ties: the first split and turns in search order
    if not _acceptable(plan):
        # No gait on the coarse grid (the search ranks with the centre of mass of radial legs, the verdict uses
        # the true one): refine each split's hip turns on a finer, wider grid (one leg at a time, keeping a change
        # when the gait ranks better), turning feet further to centre the support, and judge each with the
        # true centre of mass.
        refined = [finish(_refine(rank, *entry)) for entry in per_split]
        plan = max(refined, key=_verdict_rank)
    if settings:
        if overlapping and plan.standing_margin < NARROW_STANCE_M:
            settings = (*SHORT_SWING, *STRONG_HEADING)
        plan = _finish(design, family, plan.groups, plan.hip_offsets, "", settings)
    groups = plan.groups
    worst = min((m for i, m in enumerate(plan.phase_margins) if not plan.phase_ok(i)), default=0.0)
    if plan.standing_margin < MIN_MARGIN:
        return _cannot(plan, _why_cannot_stand(plan, len(legs) + len(wheel_ports)))
    if not _acceptable(plan):
        legs_text = "its leg" if len(legs) == 1 else f"its {len(legs)} legs"
        return _cannot(plan, f"no split of {legs_text} into two alternating groups keeps it supported: "
                             f"with the best one ({_groups_text(groups)}) the centre of mass is "
                             f"{-worst * 100:.1f} cm outside the support while a group swings "
                             f"({DYNAMIC_TOLERANCE * 100:.1f} cm allowed)")
    swing = " / ".join(_groups_text((g,)) for g in groups)
    duty = dict(plan.settings).get("duty")
    overlap = f", stances overlapping ({duty:.0%} of the cycle down)" if duty else ""
    return _with_reason(plan, f"{len(legs)} legs alternating {swing}{overlap}" + (", wheels driving" if wheel_ports
                                                                                    else ""))


def _acceptable(plan: GaitPlan) -> bool:
    return plan.standing_margin >= MIN_MARGIN and all(plan.phase_ok(i) for i in range(len(plan.phase_margins)))


def _verdict_rank(plan: GaitPlan) -> tuple:
    """``_rank`` on a finished plan: acceptable first, static before dynamic, then the wider stance."""
    worst = min(plan.phase_margins)
    if not _acceptable(plan):
        return 0, round(worst, 3), 0.0
    return 1 + (worst >= MIN_MARGIN), round(min(plan.standing_margin, 0.15), 2), round(worst, 3)


def _first(entry: tuple) -> tuple:
    return entry[0]


def _refine(rank, key: tuple, groups: tuple, combo: tuple[float, ...], rounds: int = 3) -> tuple:
    """Coordinate ascent of ``rank`` over ``FINE_HIP_OFFSETS``, from ``combo``."""
    combo = list(combo)
    for _ in range(rounds):
        improved = False
        for i in range(len(combo)):
            for turn in FINE_HIP_OFFSETS:
                trial = (*combo[:i], turn, *combo[i + 1:])
                trial_key = rank(*groups, trial)
                if trial_key > key:
                    key, combo, improved = trial_key, list(trial), True
        if not improved:
            break
    return key, groups, tuple(combo)


def _rank(worst: float, standing) -> tuple:
    """How good a gait with worst swing-phase margin ``worst`` is: statically stable beats dynamically balanced
    beats neither; within the first two, the wider standing margin wins (capped at 15 cm). A trot stays up because
    its swinging feet catch the body as it rocks, so what keeps it from tipping over sideways is how wide the feet
    stand, not how close the support line passes to the centre of mass (turning the feet in to pass closer made
    ``lnllnl`` flip in both episodes tried). Among gaits that fail, the least bad one gives the reason."""
    if worst >= MIN_MARGIN:
        return 2, round(min(standing(), 0.15), 2), round(worst, 3)
    if worst >= -DYNAMIC_TOLERANCE:
        return 1, round(min(standing(), 0.15), 2), round(worst, 3)
    return 0, round(worst, 3), 0.0


def _groups_text(groups) -> str:
    return " and ".join("legs " + "+".join(map(str, g)) if g else "no legs" for g in groups)


def _why_cannot_stand(plan: GaitPlan, n_contacts: int) -> str:
    if n_contacts < 3:
        return f"it cannot stand: {n_contacts} ground contact(s) span no area (three are needed)"
    where = "outside" if plan.standing_margin < 0 else "too close to the edge of"
    return (f"it cannot stand: the centre of mass is {where} the support of its feet and wheels "
            f"(margin {plan.standing_margin * 100:.1f} cm, {MIN_MARGIN * 100:.0f} cm needed)")


def _cannot(plan: GaitPlan, reason: str) -> GaitPlan:
    return dataclasses.replace(plan, family="none", reason=reason)


def _with_reason(plan: GaitPlan, reason: str) -> GaitPlan:
    return dataclasses.replace(plan, reason=reason)


def plan_gait(design: Design) -> GaitPlan:
    """The baseline gait for ``design`` (cached per port string)."""
    return _plan(design.to_string())
