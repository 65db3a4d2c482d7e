import numpy as np
import pytest

from fgrasp_core.checks import InputError
from grasp_service.hold_scores import hold_summary, rank_order, score_grasps
from grasp_service.planner import plan


def test_every_ranking_returns_all_three_scores_best_first(box_mesh):
    out = {}
    for rank in ("quality", "hold", "p_hold"):
        r = plan(box_mesh, n_samples=300, top_k=6, seed=2, rank=rank, object_mass=0.8)
        assert r.grasps
        assert r.rank == rank
        for g in r.grasps:
            assert g.quality > 0
            assert g.hold >= 0
            assert 0 <= g.p_hold <= 1
            d = g.to_dict()
            assert {"quality", "hold", "p_hold"} <= set(d)
        out[rank] = r
    q = [g.quality for g in out["quality"].grasps]
    h = [g.hold for g in out["hold"].grasps]
    p = [(g.p_hold, g.hold) for g in out["p_hold"].grasps]
    assert q == sorted(q, reverse=True)
    assert h == sorted(h, reverse=True)
    assert p == sorted(p, reverse=True)
    # ranking by hold finds grasps at least as strong as the best-quality ones
    assert max(h) >= max(g.hold for g in out["quality"].grasps) - 1e-9


def test_ranked_scores_equal_the_same_grasps_scored_alone(box_mesh):
    r = plan(box_mesh, n_samples=300, top_k=4, seed=2, rank="p_hold", object_mass=0.8)
    again, mass = score_grasps(box_mesh, r.grasps, object_mass=0.8)
    assert mass.source == "object_mass"
    np.testing.assert_allclose([g.hold for g in again], [g.hold for g in r.grasps], rtol=1e-6)
    np.testing.assert_allclose([g.p_hold for g in again], [g.p_hold for g in r.grasps],
                               atol=0.02)


def test_reply_carries_the_mass_and_says_when_nothing_holds(box_mesh):
    doc = plan(box_mesh, n_samples=300, top_k=3, seed=2, rank="hold", object_mass=60.0
               ).to_dict()
    assert doc["object_mass"]["kg"] == 60.0
    assert doc["object_mass"]["source"] == "object_mass"
    summary = doc["hold_summary"]
    assert summary["predicted_to_hold"] == 0
    assert summary["criterion"] == "hold >= 1"
    assert summary["none_predicted_to_hold"] is True
    assert "none of the 3 grasps is predicted to hold (hold >= 1)" in summary["warning"]
    assert summary["message"] == summary["warning"]
    heavy = plan(box_mesh, n_samples=300, top_k=3, seed=2, rank="p_hold", object_mass=60.0)
    assert heavy.hold_warning.startswith("none of the 3 grasps is predicted to hold "
                                         "(p_hold >= 0.5)")
    light = plan(box_mesh, n_samples=300, top_k=3, seed=2, density=100.0)
    assert light.object_mass.source == "density"
    assert light.to_dict()["hold_summary"]["predicted_to_hold"] == 3
    assert light.to_dict()["hold_summary"]["none_predicted_to_hold"] is False
    assert light.hold_warning is None


def test_heavier_means_proportionally_smaller_hold(box_mesh):
    a = plan(box_mesh, n_samples=200, top_k=3, seed=4, object_mass=0.5)
    b = plan(box_mesh, n_samples=200, top_k=3, seed=4, object_mass=1.0)
    np.testing.assert_allclose([g.hold for g in a.grasps], [2 * g.hold for g in b.grasps],
                               rtol=1e-6)
    assert [g.quality for g in a.grasps] == [g.quality for g in b.grasps]


@pytest.mark.parametrize(("kw", "field"), [
    ({"object_mass": -1.0}, "object_mass"), ({"object_mass": float("nan")}, "object_mass"),
    ({"density": 0.0}, "density"), ({"grip_force": 0.0}, "grip_force"),
    ({"grip_force": float("inf")}, "grip_force"), ({"rank": "luck"}, "rank"),
    ({"rank": "hold", "score_hold": False}, "rank"),
])
def test_bad_hold_inputs_are_errors_naming_the_field(box_mesh, kw, field):
    with pytest.raises(InputError, match=field) as exc:
        plan(box_mesh, n_samples=50, **kw)
    assert exc.value.field == field


def test_without_hold_scores_the_grasps_carry_none(box_mesh):
    r = plan(box_mesh, n_samples=200, top_k=3, seed=1, score_hold=False)
    assert all(g.hold is None and g.p_hold is None for g in r.grasps)
    assert "hold" not in r.to_dict()["grasps"][0]
    assert "object_mass" not in r.to_dict()


def test_empty_grasp_list_is_refused(box_mesh):
    with pytest.raises(InputError, match="empty") as exc:
        score_grasps(box_mesh, [])
    assert exc.value.field == "grasps"


def test_rank_order_breaks_ties():
    q = np.array([0.1, 0.3, 0.2, 0.3])
    hold = np.array([2.0, 1.0, 2.0, 0.5])
    p = np.array([1.0, 1.0, 1.0, 0.2])
    assert rank_order(q, None, None, "quality").tolist() == [1, 3, 2, 0]
    assert rank_order(q, hold, None, "hold").tolist() == [2, 0, 1, 3]
    assert rank_order(q, hold, p, "p_hold").tolist() == [2, 0, 1, 3]
    assert hold_summary([], "p_hold")["message"] == "no grasp to score"
    assert hold_summary([], "p_hold")["none_predicted_to_hold"] is False


def _scored(hold, p_hold):
    from grasp_service.grasp import Grasp

    return Grasp(pose=np.eye(4), width=0.05, contacts=np.zeros((2, 3)), normals=np.eye(3)[:2],
                 contact_mu=np.full(2, 0.5), contact_mu_var=np.zeros(2), quality=0.01,
                 friction_mode="estimated", hold=hold, p_hold=p_hold)


def test_a_grasp_that_holds_at_the_mean_but_is_unlikely_to_is_not_predicted_to_hold():
    grasps = [_scored(1.05, 0.3), _scored(0.8, 0.1)]
    by_p = hold_summary(grasps, "p_hold")
    assert by_p["criterion"] == "p_hold >= 0.5"
    assert (by_p["predicted_to_hold"], by_p["hold_at_mean"]) == (0, 1)
    assert by_p["none_predicted_to_hold"] is True
    assert "1 would hold at the mean friction, but none is likely to" in by_p["warning"]
    assert "probability 0.30" in by_p["warning"]
    by_hold = hold_summary(grasps, "hold")      # ranked by hold: hold >= 1 is the criterion
    assert by_hold["criterion"] == "hold >= 1"
    assert by_hold["predicted_to_hold"] == 1
    assert by_hold["none_predicted_to_hold"] is False
    assert by_hold["warning"] is None
    one_likely = hold_summary([_scored(0.95, 0.5), _scored(2.0, 0.2)], "quality")
    assert one_likely["predicted_to_hold"] == 1     # p_hold 0.5 counts
    assert one_likely["none_predicted_to_hold"] is False
