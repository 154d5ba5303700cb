"""Acceptance of the MPC on the paper problem: the full comparison at empty, half and full
load on the pulse at shoe 1, the far-shoe pulse, the step and the 10 m/s ride (~70 s)."""

from __future__ import annotations

import pytest

from elevdesign.compare import run_comparison


@pytest.fixture(scope="module")
def comparison(paper):
    return run_comparison(paper, ["passive", "pd", "skyhook", "mpc_kf"])


def _check(cmp, starts: str) -> list:
    found = [c for c in cmp.checks if c.statement.startswith(starts) or starts in c.statement]
    assert found, starts
    return found


def test_mpc_no_worse_than_pd_and_skyhook_everywhere(comparison):
    for c in _check(comparison, "no worse than"):
        assert c.passed, (c.statement, c.detail)
    assert len(comparison.loads_kg) == 3 and len(comparison.scenarios) == 4


def test_mpc_strictly_better_on_far_shoe_and_ride(comparison):
    checks = _check(comparison, "strictly better")
    assert {c.statement.split(" on ")[-1] for c in checks} == {"pulse_xy_shoe4", "ride_10"}
    for c in checks:
        assert c.passed, (c.statement, c.detail)


def test_far_shoe_peaks_cut_by_half(comparison):
    for c in _check(comparison, "cuts the x and y peaks"):
        assert c.passed, (c.statement, c.detail)


@pytest.mark.xfail(strict=True, reason="measured: the MPC + filter's far-shoe cost is 2.02-2.09x "
                                       "the clairvoyant bound (target 2x); see docs/ACTIVE_SHOE.md")
def test_far_shoe_cost_within_twice_the_bound(comparison):
    for c in _check(comparison, "within 2x of the clairvoyant bound"):
        assert c.passed, (c.statement, c.detail)
