"""The take-over thesis' Table 5.2 recomputed from its Table 5.1 counts (values checked by hand)."""

import math

import pytest

from codriver.eval.tor_thesis import TABLE_5_2, TABLE_5_2_PRINTED_MEAN, recompute_table_5_2


def test_recomputed_table_5_2_by_hand():
    rows = {r.participant: r for r in recompute_table_5_2()}
    # participant 2: AI 29/45, human 14/45; SE = sqrt(29*16 + 14*31) / 45^1.5 = sqrt(898) / 301.87
    se = math.sqrt(29 * 16 + 14 * 31) / 45**1.5
    assert rows[2].z_unpooled == pytest.approx((15 / 45) / se) == pytest.approx(3.3578, abs=1e-4)
    # pooled: p = 43/90, SE = sqrt(p (1 - p) 2/45)
    assert rows[2].z_pooled == pytest.approx((15 / 45) / math.sqrt(43 / 90 * 47 / 90 * 2 / 45))
    # participant 10: AI 58/75, human 43/75; printed 0.773, the counts give z = 2.673 (p = 0.0075): significant
    assert rows[10].z_unpooled == pytest.approx(2.6729, abs=1e-4) and rows[10].p_unpooled < 0.01
    assert not rows[10].printed_rejects and rows[10].recomputed_rejects
    # McNemar over the pairings the margins allow: b - c = 15, b + c from 15 (p = 2 / 2^15) to 32 + 17
    assert rows[10].mcnemar_p_low == pytest.approx(2 * 0.5**15)
    assert rows[10].mcnemar_p_high == pytest.approx(2 * sum(math.comb(49, k) for k in range(18)) / 2**49)
    assert rows[10].mcnemar_p_high < 0.05
    # participants 8 and 12 share counts (44/75 vs 40/75) and the printed 0.5867; the counts give 0.6589
    assert rows[8].z_unpooled == rows[12].z_unpooled == pytest.approx(4 / 75 / math.sqrt((44 * 31 + 40 * 35) / 75**3))
    assert rows[8].z_unpooled == pytest.approx(0.6589, abs=1e-4)
    # participant 9's human side counts 81 situations against the model's 75: not paired
    assert (rows[9].n_ai, rows[9].n_human, rows[9].mcnemar_p_low) == (75, 81, None)
    mismatched = sorted(r.participant for r in rows.values() if not r.printed_matches)
    assert mismatched == [4, 6, 8, 9, 10, 11, 12]
    assert sorted(r.participant for r in rows.values() if r.recomputed_rejects) == [2, 10]


def test_the_printed_mean_is_not_the_mean_of_the_printed_table():
    printed_mean = sum(z for _, z, _ in TABLE_5_2) / len(TABLE_5_2)
    assert printed_mean == pytest.approx(0.8542917, abs=1e-7)
    assert abs(printed_mean - TABLE_5_2_PRINTED_MEAN) > 5e-4
