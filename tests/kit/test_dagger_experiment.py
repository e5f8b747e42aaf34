"""The C5-C7 experiment's bookkeeping: slopes, labels to the target, the claims' verdicts, the safety rule."""

from __future__ import annotations

import numpy as np

from course_il.experiments import dagger as E
from course_il.interactive import unsafe_state


def test_slope_of_power_laws() -> None:
    T = np.array([4, 8, 16, 32, 64])
    assert abs(E._slope(T, 0.01 * T) - 1.0) < 1e-9
    assert abs(E._slope(T, 0.01 * T ** 2) - 2.0) < 1e-9
    lo, hi = E._t_interval([1.0, 1.2, 1.1, 0.9, 1.0])
    assert lo < 1.04 < hi


def _run(seed, points):
    return {"seed": seed, "points": [{"labels": n, "successes": k, "episodes": 10} for n, k in points]}


def _hw(dagger_pts, bc_pts, hg_pts, unsafe=(5, 0)):
    hw = {"expert": [{"seed": s, "successes": 10, "episodes": 10} for s in (0, 1)], "bc": [], "dagger": [], "hg": []}
    for s in (0, 1):
        hw["bc"].append(_run(s, bc_pts))
        hw["dagger"].append({**_run(s, dagger_pts), "n_unsafe": unsafe[0], "n_interventions": 0,
                             "n_expert_labels": 0, "labels_total": dagger_pts[-1][0]})
        hw["hg"].append({**_run(s, hg_pts), "n_unsafe": unsafe[1], "n_interventions": 4, "n_expert_labels": 0,
                         "labels_total": hg_pts[-1][0]})
    return hw


def test_c6_holds_when_bc_needs_three_times_the_labels_or_never_gets_there() -> None:
    dagger = [(800, 0), (1500, 10)]
    c6, c7 = E._c6_c7(_hw(dagger, [(800, 0), (4500, 10)], [(800, 0), (1000, 10)]))
    assert c6.holds and c6.measured["per_seed"][0]["dagger_labels_to_target"] == 1500
    c6, _ = E._c6_c7(_hw(dagger, [(800, 0), (3000, 10)], [(800, 0), (1000, 10)]))
    assert not c6.holds  # BC got there with only 2x the labels
    c6, _ = E._c6_c7(_hw(dagger, [(800, 0), (6000, 3)], [(800, 0), (1000, 10)]))
    assert c6.holds  # BC never got there, and it tried >= 3x DAgger's labels
    c6, _ = E._c6_c7(_hw(dagger, [(800, 0), (3000, 3)], [(800, 0), (1000, 10)]))
    assert not c6.holds  # BC never got there, but it was not tried far enough to say
    assert c7.holds and c7.measured["unsafe_hg"] == 0 and c7.measured["unsafe_dagger"] == 10


def test_c7_needs_the_success_fewer_labels_and_fewer_unsafe_events() -> None:
    dagger = [(800, 0), (1500, 10)]
    _, c7 = E._c6_c7(_hw(dagger, [(800, 0)], [(800, 0), (1000, 8)]))
    assert not c7.holds  # 80 % against 100 %
    _, c7 = E._c6_c7(_hw(dagger, [(800, 0)], [(800, 0), (2000, 10)]))
    assert not c7.holds  # more labels than DAgger
    _, c7 = E._c6_c7(_hw(dagger, [(800, 0)], [(800, 0), (1000, 10)], unsafe=(2, 2)))
    assert not c7.holds  # no fewer unsafe events


def test_unsafe_state_rule() -> None:
    def obs(y=0.0, dx=50.0, dv=0.0):
        return np.array([y / 5.25, 0.0, 0.2, dx / 100.0, dv / 20.0], dtype=np.float32)

    assert not unsafe_state(obs(), {})
    assert unsafe_state(obs(y=1.0), {}) and unsafe_state(obs(y=3.5 - 0.9), {})
    assert not unsafe_state(obs(y=3.5 + 0.5), {})  # near the left lane's centre
    assert unsafe_state(obs(dx=10.0, dv=-5.0), {})  # (10 - 4.5) / 5 = 1.1 s to collision
    assert not unsafe_state(obs(dx=30.0, dv=-5.0), {})  # 5.1 s
    assert not unsafe_state(obs(y=3.5, dx=10.0, dv=-5.0), {})  # another lane
