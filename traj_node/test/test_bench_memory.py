"""
The reliability bench's memory verdict for Cartesian goals planned one after another.

The node's RSS is read after every goal; the bench judges the growth over the second half
of the goals, per 100 goals. Synthetic readings, no node.
"""

import math
from pathlib import Path
import sys

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / 'bench'))
import bench_reliability as rel  # noqa: E402, I100


def test_growth_is_the_second_halfs_per_100_goals():
    # 0.1 MB per goal throughout: 10 MB per 100 goals.
    assert rel.rss_growth_per_100(100.0 + 0.1 * np.arange(401)) == pytest.approx(10.0)
    # 60 MB in the first 200 goals, nothing after: levelled off.
    levelled = np.concatenate([100.0 + 0.3 * np.arange(201), np.full(200, 160.0)])
    assert rel.rss_growth_per_100(levelled) == 0.0
    # Too few goals in the second half to say.
    assert math.isnan(rel.rss_growth_per_100(np.arange(19.0)))
    assert rel.rss_growth_per_100(np.arange(21.0)) == pytest.approx(100.0)


@pytest.mark.parametrize('growth, goals, verdict', [
    (4.99, 400, True), (5.0, 400, False), (38.0, 400, False), (0.0, 99, None),
    (math.nan, 400, None)])
def test_the_memory_row_is_judged_from_100_goals(growth, goals, verdict):
    scenario = rel.Scenario('cartesian_memory', None)
    scenario.extra.update(rss_growth_mb_per_100=growth, cartesian_goals=goals)
    rows = [row for row in rel.verdicts([scenario]) if row[1] == 'cartesian_memory']
    assert len(rows) == 1
    target, _, figure, met = rows[0]
    assert target == 'Cartesian goals: RSS levels off (second half < 5 MB per 100 goals)'
    assert met is verdict
    assert f'over {goals} goals' in figure
