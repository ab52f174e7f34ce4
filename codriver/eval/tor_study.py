"""The take-over study's comparison: a model against its held-out driver, paired on situations.

Per fold (take-over thesis §5.5, with the paired tests the design calls for): the outcome by McNemar's
exact test on the situations where exactly one of the two reached the segment end, beside the
thesis' two-proportion z (unpooled, §5.2.2, and pooled); average speed and reaction time by paired
t-tests over the situations where both have a value (a driver that never reacts has none); the
reaction method as counts. Across folds: Holm's correction of each family of p-values, and the
effect sizes with their intervals (outcome difference with its Wald interval, mean paired
differences with t intervals).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from codriver.envs import REACTION_METHODS
from codriver.eval.statistics import holm_correction, mcnemar_test, paired_t_test, two_proportion_z_test

ALPHA = 0.05
FAMILIES = ("outcome_mcnemar", "outcome_z_unpooled", "outcome_z_pooled", "average_speed", "reaction_time")


@dataclass(frozen=True)
class FoldComparison:
    """One fold: the model (a) against its held-out participant (b) on the same ``situations``."""

    participant: str
    situations: int
    model_positive: int
    human_positive: int
    outcome_mcnemar_p: float
    discordant_model_only: int
    discordant_human_only: int
    outcome_z_unpooled: float
    outcome_z_unpooled_p: float
    outcome_z_pooled: float
    outcome_z_pooled_p: float
    outcome_difference: float
    outcome_ci: tuple[float, float]
    model_speed_mps: float
    human_speed_mps: float
    average_speed_p: float
    speed_difference_mps: float
    speed_ci_mps: tuple[float, float]
    speed_d_z: float
    reaction_pairs: int
    model_reaction_s: float
    human_reaction_s: float
    reaction_time_p: float
    reaction_difference_s: float
    reaction_ci_s: tuple[float, float]
    model_methods: dict[str, int]
    human_methods: dict[str, int]

    def p_value(self, family: str) -> float:
        return {
            "outcome_mcnemar": self.outcome_mcnemar_p,
            "outcome_z_unpooled": self.outcome_z_unpooled_p,
            "outcome_z_pooled": self.outcome_z_pooled_p,
            "average_speed": self.average_speed_p,
            "reaction_time": self.reaction_time_p,
        }[family]

    def to_dict(self) -> dict:
        return asdict(self)


def _records(name: str, records: Mapping[str, np.ndarray], n: int | None) -> dict[str, np.ndarray]:
    out = {key: np.asarray(records[key]) for key in ("positive", "average_speed", "reaction_time", "reaction_method")}
    sizes = {key: value.shape for key, value in out.items()}
    if len({shape for shape in sizes.values()}) != 1 or len(out["positive"].shape) != 1:
        raise ValueError(f"compare_fold: {name} records must be 1-D and of one length, got {sizes}")
    if n is not None and out["positive"].shape[0] != n:
        raise ValueError(f"compare_fold: {name} has {out['positive'].shape[0]} situations, the other side {n}")
    return out


def _method_counts(codes: np.ndarray) -> dict[str, int]:
    counts = np.bincount(codes.astype(np.int64), minlength=len(REACTION_METHODS))
    return {name: int(c) for name, c in zip(REACTION_METHODS, counts, strict=True)}


def _paired(a: np.ndarray, b: np.ndarray):
    """Paired t-test of a - b, or NaNs where fewer than 2 pairs or no spread of the differences."""
    if a.size < 2 or np.all(a - b == (a - b)[0]):
        nan = float("nan")
        return nan, nan, (nan, nan), nan
    result = paired_t_test(a, b)
    return result.p_value, result.mean_difference, (result.ci_low, result.ci_high), result.effect_size


def compare_fold(participant: str, model: Mapping[str, np.ndarray], human: Mapping[str, np.ndarray]) -> FoldComparison:
    """Compare the model's TOR records with the participant's, situation by situation.

    ``model`` and ``human``: [N] arrays ``positive`` (bool), ``average_speed`` (m/s), ``reaction_time``
    (s, negative where the driver never reacted) and ``reaction_method`` (codes of ``REACTION_METHODS``),
    row i of both being the same situation.
    """
    human = _records("human", human, None)
    model = _records("model", model, human["positive"].shape[0])
    n = human["positive"].shape[0]
    mp, hp = model["positive"].astype(bool), human["positive"].astype(bool)
    mcnemar = mcnemar_test(mp, hp)
    unpooled = two_proportion_z_test(int(mp.sum()), n, int(hp.sum()), n, pooled=False)
    pooled = two_proportion_z_test(int(mp.sum()), n, int(hp.sum()), n, pooled=True)
    speed_p, speed_diff, speed_ci, speed_dz = _paired(model["average_speed"], human["average_speed"])
    reacted = (model["reaction_time"] >= 0) & (human["reaction_time"] >= 0)
    mr, hr = model["reaction_time"][reacted], human["reaction_time"][reacted]
    reaction_p, reaction_diff, reaction_ci, _ = _paired(mr, hr)
    return FoldComparison(
        participant=participant,
        situations=n,
        model_positive=int(mp.sum()),
        human_positive=int(hp.sum()),
        outcome_mcnemar_p=mcnemar.p_value,
        discordant_model_only=mcnemar.b,
        discordant_human_only=mcnemar.c,
        outcome_z_unpooled=unpooled.statistic,
        outcome_z_unpooled_p=unpooled.p_value,
        outcome_z_pooled=pooled.statistic,
        outcome_z_pooled_p=pooled.p_value,
        outcome_difference=unpooled.difference,
        outcome_ci=(unpooled.ci_low, unpooled.ci_high),
        model_speed_mps=float(model["average_speed"].mean()),
        human_speed_mps=float(human["average_speed"].mean()),
        average_speed_p=speed_p,
        speed_difference_mps=speed_diff,
        speed_ci_mps=speed_ci,
        speed_d_z=speed_dz,
        reaction_pairs=int(reacted.sum()),
        model_reaction_s=float(mr.mean()) if mr.size else float("nan"),
        human_reaction_s=float(hr.mean()) if hr.size else float("nan"),
        reaction_time_p=reaction_p,
        reaction_difference_s=reaction_diff,
        reaction_ci_s=reaction_ci,
        model_methods=_method_counts(model["reaction_method"]),
        human_methods=_method_counts(human["reaction_method"]),
    )


def study_decisions(folds: Sequence[FoldComparison], alpha: float = ALPHA) -> dict[str, dict]:
    """Per family of ``FAMILIES``: raw and Holm-adjusted p-values, and which folds differ significantly.

    A fold whose test could not be computed (NaN p: no reaction pairs, identical differences) counts as
    not rejected and is left out of the family's Holm correction.
    """
    decisions = {}
    for family in FAMILIES:
        p = np.array([fold.p_value(family) for fold in folds], dtype=np.float64)
        finite = np.isfinite(p)
        adjusted = np.full_like(p, np.nan)
        if finite.any():
            adjusted[finite] = holm_correction(p[finite], alpha=alpha).p_adjusted
        raw_reject = finite & (np.nan_to_num(p, nan=1.0) < alpha)
        holm_reject = finite & (np.nan_to_num(adjusted, nan=1.0) <= alpha)
        decisions[family] = {
            "p": p.tolist(),
            "p_holm": adjusted.tolist(),
            "significant": raw_reject.tolist(),
            "significant_holm": holm_reject.tolist(),
            "not_different": int((~raw_reject).sum()),
            "not_different_holm": int((~holm_reject).sum()),
        }
    return decisions
