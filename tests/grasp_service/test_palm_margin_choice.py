"""The palm margin's choice (benchmarks/palm_margin.py): the table of what each margin keeps
and the rule that picks one, on executed grasps with known rejecting margins."""

import pytest

from benchmarks import palm_margin as pm


def _rows():
    # 10 grasps rejected from 2 mm (palm on the rim: all failed), 10 from 10 mm (half
    # held), 20 never (15 held); every one predicted to hold
    rows = [{"rejected_from": 0.002, "success": False, "palm_contact": True, "p_hold": 0.9}
            for _ in range(10)]
    rows += [{"rejected_from": 0.010, "success": i < 5, "palm_contact": False, "p_hold": 0.8}
             for i in range(10)]
    rows += [{"rejected_from": float("inf"), "success": i < 15, "palm_contact": False,
              "p_hold": 0.7} for i in range(20)]
    return rows


def test_the_table_counts_what_each_margin_keeps():
    lines = {ln["margin_m"]: ln for ln in pm.table(_rows())}
    assert lines[0.0]["kept"] == 40
    assert lines[0.0]["palm_contacts_kept"] == 10
    assert lines[0.002]["kept"] == 30
    assert lines[0.002]["removed"] == 10
    assert lines[0.002]["removed_held"] == 0
    assert lines[0.002]["palm_contacts_kept"] == 0
    assert lines[0.002]["predicted_rate"] == pytest.approx(20 / 30)
    assert lines[0.010]["kept"] == 20
    assert lines[0.010]["predicted_rate"] == pytest.approx(15 / 20)
    assert lines[0.020]["kept"] == 20


def test_the_rule_takes_the_smallest_margin_within_one_trial_of_the_best():
    lines = pm.table(_rows())
    # best 0.75 (10 mm and up, 20 grasps): one trial is 0.05, and 2 mm's 0.667 is not
    # within it, so 10 mm
    assert pm.choose(lines) == pytest.approx(0.010)
    # one more held grasp among those removed from 10 mm brings 2 mm within a trial
    rows = _rows()
    rows[15]["success"] = True
    rows[16]["success"] = True
    assert pm.choose(pm.table(rows)) == pytest.approx(0.002)
