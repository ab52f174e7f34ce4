"""The take-over thesis' printed results (chapter 5, Tables 5.1-5.4) and Table 5.2 recomputed from Table 5.1.

The thesis compares each participant with the model of the fold that left them out on the same road
segments and TOR positions. Table 5.1 gives each side's positive and negative outcome counts, Table 5.2
a "standard error" (§5.2.2's formula; the values are in fact the z statistic (p1 - p2) / SE) against a
critical value from a t table, Tables 5.3 and 5.4 the paired t-test p-values of average speed and
reaction time. ``recompute_table_5_2`` redoes Table 5.2 with ``two_proportion_z_test`` (unpooled, as
§5.2.2, and pooled) and bounds McNemar's test, the paired test the design calls for, over every
pairing of the outcomes that the margins allow (the thesis does not print the discordant counts).
"""

from __future__ import annotations

from dataclasses import dataclass

from codriver.eval.statistics import mcnemar_range_from_margins, two_proportion_z_test

TABLE_5_1 = (
    # (participant, AI positive, AI negative, human positive, human negative)
    (1, 34, 17, 34, 17),
    (2, 29, 16, 14, 31),
    (3, 29, 19, 28, 20),
    (4, 37, 18, 30, 25),
    (5, 41, 34, 40, 35),
    (6, 47, 28, 41, 34),
    (7, 45, 30, 40, 35),
    (8, 44, 31, 40, 35),
    (9, 49, 26, 48, 33),
    (10, 58, 17, 43, 32),
    (11, 48, 27, 45, 30),
    (12, 44, 31, 40, 35),
)
"""Table 5.1: AI and human outcomes after a TOR, in participant order."""

TABLE_5_2 = (
    # (participant, printed "standard error", printed critical value)
    (1, 0.0, 1.9845),
    (2, 3.4, 1.9878),
    (3, 0.1993, 1.986),
    (4, 1.209, 1.9827),
    (5, 0.1647, 1.9766),
    (6, 1.209, 1.9766),
    (7, 0.8298, 1.9766),
    (8, 0.5867, 1.9766),
    (9, 0.6533, 1.9766),
    (10, 0.773, 1.9766),
    (11, 0.64, 1.9766),
    (12, 0.5867, 1.9766),
)
"""Table 5.2 as printed; §5.5.1 gives their mean as 0.85354167."""

TABLE_5_2_PRINTED_MEAN = 0.85354167

TABLE_5_3_P = (0.929, 0.001, 0.945, 0.855, 0.227, 0.743, 0.521, 0.729, 0.196, 0.320, 0.295, 0.497)
"""Table 5.3: paired t-test p-values of average speed, participants 1-12 (participant 2 printed as "<0.001")."""

TABLE_5_4_P = (0.069, 0.006, 0.791, 0.866, 0.468, 0.305, 0.223, 0.002, 0.077, 0.028, 0.208, 0.905)
"""Table 5.4: paired t-test p-values of reaction time, participants 1-12."""

THESIS_HUMAN_MEAN_REACTION_S = 1.6025
"""§5.5.3: the human drivers' mean reaction time (the models': 1.21 s)."""

PRINTED_RELATIVE_TOLERANCE = 0.05
"""How far (relative, or 0.01 absolute) a printed Table 5.2 value may lie from the recomputed unpooled z:
the table prints 1 to 4 decimals, and some rows differ from the counts by a few per cent for no stated reason."""


@dataclass(frozen=True)
class RecomputedRow:
    """One participant of Table 5.2, recomputed from Table 5.1."""

    participant: int
    n_ai: int
    n_human: int
    printed_z: float
    printed_critical: float
    z_unpooled: float
    p_unpooled: float
    z_pooled: float
    p_pooled: float
    mcnemar_p_low: float | None
    """Smallest exact McNemar p over the pairings the margins allow (None when n_ai != n_human)."""
    mcnemar_p_high: float | None

    @property
    def printed_matches(self) -> bool:
        gap = abs(self.printed_z - self.z_unpooled)
        return gap <= max(0.01, PRINTED_RELATIVE_TOLERANCE * abs(self.z_unpooled))

    @property
    def printed_rejects(self) -> bool:
        return abs(self.printed_z) > self.printed_critical

    @property
    def recomputed_rejects(self) -> bool:
        """The thesis' own test (unpooled z) at the normal critical value 1.96, two-sided 5 %."""
        return self.p_unpooled < 0.05


def recompute_table_5_2() -> list[RecomputedRow]:
    """Table 5.2 from Table 5.1: the z statistic (AI minus human) unpooled and pooled, and McNemar bounds."""
    rows = []
    for (participant, ai_pos, ai_neg, human_pos, human_neg), (_, printed, critical) in zip(
        TABLE_5_1, TABLE_5_2, strict=True
    ):
        n_ai, n_human = ai_pos + ai_neg, human_pos + human_neg
        unpooled = two_proportion_z_test(ai_pos, n_ai, human_pos, n_human, pooled=False)
        pooled = two_proportion_z_test(ai_pos, n_ai, human_pos, n_human, pooled=True)
        low = high = None
        if n_ai == n_human:
            most, least = mcnemar_range_from_margins(ai_pos, human_pos, n_ai)
            low, high = most.p_value, least.p_value
        rows.append(
            RecomputedRow(
                participant,
                n_ai,
                n_human,
                printed,
                critical,
                unpooled.statistic,
                unpooled.p_value,
                pooled.statistic,
                pooled.p_value,
                low,
                high,
            )
        )
    return rows


def format_recomputed_table(rows: list[RecomputedRow]) -> str:
    """Markdown table of ``recompute_table_5_2``'s rows, mismatches marked."""
    lines = [
        "| participant | n AI / human | printed z | critical | z unpooled | p | z pooled | p | McNemar p | note |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        mcnemar = "n differs" if r.mcnemar_p_low is None else f"{r.mcnemar_p_low:.2g}-{r.mcnemar_p_high:.2g}"
        notes = []
        if r.n_ai != r.n_human:
            notes.append("unequal n on paired situations")
        if not r.printed_matches:
            notes.append("printed value does not follow")
        if r.printed_rejects != r.recomputed_rejects:
            notes.append("decision flips")
        lines.append(
            f"| {r.participant} | {r.n_ai} / {r.n_human} | {r.printed_z:g} | {r.printed_critical:g} | "
            f"{r.z_unpooled:.4f} | {r.p_unpooled:.4f} | {r.z_pooled:.4f} | {r.p_pooled:.4f} | {mcnemar} | "
            f"{'; '.join(notes)} |"
        )
    return "\n".join(lines)
