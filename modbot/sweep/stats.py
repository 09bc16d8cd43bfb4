"""The statistics a sweep's report decides with: Student's t intervals over seeds, and over seed-paired differences.

Seeds are the unit of replication: each seed of a recipe is one draw of everything random in a training run, so an
arm's figure over n seeds has a t interval with n - 1 degrees of freedom, and two arms run on the same seeds are
compared by the per-seed differences (a paired t interval), which removes the share of the spread that a seed
gives both arms alike. The intervals come from scipy (``scipy.stats.ttest_1samp(...).confidence_interval``).

When every seed gives the same difference (a share such as breadth often moves in whole designs), the t interval
shrinks to that point and would decide on two seeds; such a difference is judged by the exact sign test instead
(``scipy.stats.binomtest``): n seeds all one way have p = 2 · 0.5^n, so at 95 % it takes six.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from scipy import stats

LEVEL = 0.95


def summarise(values: Sequence[float], level: float = LEVEL) -> dict:
    """``n``, ``mean``, sample ``sd`` and the ``ci`` [low, high] of the mean at ``level`` (t interval). Under two
    values there is no spread to estimate: ``sd`` and ``ci`` are None."""
    x = np.asarray(values, dtype=float)
    n = len(x)
    if n == 0:
        return {"n": 0, "mean": None, "sd": None, "ci": None}
    mean = float(x.mean())
    if n < 2:
        return {"n": n, "mean": mean, "sd": None, "ci": None}
    sd = float(x.std(ddof=1))
    if sd == 0:  # every seed gave the same figure: the interval is that point (scipy would give nan)
        return {"n": n, "mean": mean, "sd": 0.0, "ci": [mean, mean]}
    interval = stats.ttest_1samp(x, 0.0).confidence_interval(level)
    return {"n": n, "mean": mean, "sd": sd, "ci": [float(interval.low), float(interval.high)]}


def verdict(ci: Sequence[float] | None, level: float = LEVEL) -> str:
    """"better" when the whole interval of (arm − reference) is above zero, "worse" when below, else can't tell."""
    if ci is not None and ci[0] > 0:
        return "better"
    if ci is not None and ci[1] < 0:
        return "worse"
    return f"can't tell at {level:.0%}".replace("%", " %")


def paired(arm: Mapping[int, float], reference: Mapping[int, float], level: float = LEVEL) -> dict:
    """The arm minus the reference over the seeds both have: the differences' ``summarise`` plus the ``seeds`` used,
    the two-sided paired t test's ``p`` and the ``verdict``."""
    seeds = sorted(set(arm) & set(reference))
    diffs = [float(arm[s]) - float(reference[s]) for s in seeds]
    out = {"seeds": seeds, "differences": diffs, **summarise(diffs, level)}
    out["p"] = (float(stats.ttest_rel([arm[s] for s in seeds], [reference[s] for s in seeds]).pvalue)
                if len(seeds) >= 2 and out["sd"] else None)
    out["verdict"] = verdict(out["ci"], level)
    if out["sd"] == 0 and out["mean"] != 0:  # every seed the same way by the same amount: the sign test
        out["p"] = float(stats.binomtest(len(diffs), len(diffs), 0.5).pvalue)
        if out["p"] >= 1 - level:
            out["verdict"] = verdict(None, level)
    return out
