from thetaplan import plan


def test_plan_small_budget_is_certified(bridge):
    p = plan(bridge, particles=20, iterations=20, seed=1)
    assert p.evaluations == 400
    assert len(p.history) == 20
    assert p.centroid.shape == (12, 3)
