"""What `pmexo converge` concludes from its measurements: an order only where the difference
converges, the largest step only below which every step passes, and a recommendation never both
dearer and less accurate than the default."""

import pytest

from pmexo_fmu.studies.converge import Point, largest_step_within, observed_orders, recommend


def _p(sweep, pn, me, diff):
    return Point(sweep, pn, me, diff, diff, 1.0, 0.0, 0.0, 1.0)


# the sweeps the issue reported: 0.5 ms worse than 1 ms for the pneumatics
PNEU = [_p("pneumatics", 0.25, 0.25, 0.0574), _p("pneumatics", 0.5, 0.25, 0.208), _p("pneumatics", 1.0, 0.25, 0.108),
        _p("pneumatics", 2.0, 0.25, 0.31)]


def test_no_order_where_the_difference_does_not_shrink_with_the_step():
    orders, why = observed_orders(PNEU, "pneumatics_ms")
    assert orders == [] and "0.5 ms is no closer than 1 ms" in why
    mono = [_p("together", h, h, 0.1 * h) for h in (0.25, 0.5, 1.0)]
    orders, why = observed_orders(mono, "pneumatics_ms")
    assert why is None and orders == pytest.approx([1.0, 1.0])


def test_the_largest_step_within_the_tolerance_has_every_finer_step_within_too():
    assert largest_step_within(PNEU, "pneumatics_ms", 0.1) == 0.25  # 1 ms passes only by luck: 0.5 ms fails
    assert largest_step_within(PNEU, "pneumatics_ms", 0.25) == 1.0
    assert largest_step_within(PNEU, "pneumatics_ms", 0.01) is None


def test_the_recommendation_is_never_dearer_and_less_accurate_than_the_default():
    default = _p("together", 1.0, 1.0, 0.04645)
    finer = _p("recommended", 0.25, 2.0, 0.0574)  # what was once recommended: 5 steps/ms against 2, less accurate
    rec = recommend([default, finer], 0.1, (1.0, 1.0))
    assert (rec.pneumatics_ms, rec.mechanics_ms) == (1.0, 1.0)
    cheaper = _p("together", 2.0, 2.0, 0.09)
    assert recommend([default, finer, cheaper], 0.1, (1.0, 1.0)) is cheaper  # within, and cheaper
    assert recommend([default, finer, cheaper], 0.01, (1.0, 1.0)) is None
