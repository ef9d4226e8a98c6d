"""The kinematic skill metrics on synthetic signals with known answers: a straight line at constant
speed, a minimum-jerk reach, the same reach with tremor, a reach with a pause."""

import math

import numpy as np
import pytest

from roboscope_gym.assessment import metrics as M

DT = 1.0 / 25.0  # the recorder's 25 frames per second
FINE = 1.0 / 500.0


def _min_jerk(distance: float, duration: float, dt: float, start=(0.0, 0.0, 0.0)) -> np.ndarray:
    t = np.arange(0.0, duration + dt / 2, dt) / duration
    s = distance * (10 * t**3 - 15 * t**4 + 6 * t**5)
    return np.asarray(start) + np.outer(s, [1.0, 0.0, 0.0])


def test_a_straight_line_at_constant_speed():
    t = np.arange(0.0, 2.0 + DT / 2, DT)
    p = np.outer(0.02 * t, [0.6, 0.8, 0.0])  # 20 mm/s for 2 s: 40 mm
    assert M.path_length_m(p) == pytest.approx(0.04)
    assert M.economy_of_motion(p) == pytest.approx(1.0)
    v = M.tip_speed(p, DT)
    assert np.allclose(v, 0.02)
    assert M.idle_time_s(v, DT) == 0.0 and M.submovements(v, DT) == 1


def test_a_detour_costs_economy_and_motion_along_the_shaft_is_depth():
    p = np.array([[0.0, 0.0, 0.0], [0.03, 0.04, 0.0], [0.06, 0.0, 0.0]])  # 100 mm path for 60 mm
    assert M.economy_of_motion(p) == pytest.approx(0.6)
    port = np.array([0.0, 0.0, 0.1])
    inout = np.array([[0.0, 0.0, 0.05], [0.0, 0.0, 0.02], [0.0, 0.0, 0.04]])  # 30 mm in, 20 mm out
    assert M.depth_path_m(inout, port) == pytest.approx(0.05)
    sideways = np.array([[0.0, 0.0, 0.05], [0.01, 0.0, 0.05]])
    assert M.depth_path_m(sideways, port) == pytest.approx(math.hypot(0.01, 0.05) - 0.05)


def test_a_minimum_jerk_reach_has_the_analytic_ldlj_and_one_submovement():
    p = _min_jerk(0.05, 1.0, FINE)
    v = M.tip_speed(p, FINE)
    assert M.ldlj(v, FINE) == pytest.approx(-math.log(204.8), abs=0.05)  # -5.32, the closed form
    assert M.submovements(v, FINE) == 1
    assert -2.0 < M.sparc(v, FINE) < -1.2  # a single smooth bell: SPARC near -1.4


def test_tremor_makes_a_reach_less_smooth():
    p = _min_jerk(0.05, 1.0, FINE)
    t = np.arange(len(p)) * FINE
    shaky = p + np.outer(0.0002 * np.sin(2 * np.pi * 6.0 * t), [1.0, 0.0, 0.0])  # 0.2 mm at 6 Hz, along the reach
    smooth_v, shaky_v = M.tip_speed(p, FINE), M.tip_speed(shaky, FINE)
    assert M.ldlj(shaky_v, FINE) < M.ldlj(smooth_v, FINE) - 1.0
    assert M.sparc(shaky_v, FINE) < M.sparc(smooth_v, FINE) - 0.3
    assert M.path_length_m(shaky) > M.path_length_m(p)


def test_a_pause_is_idle_time_and_splits_the_reach_in_two():
    a = _min_jerk(0.03, 1.0, DT)
    rest = np.repeat(a[-1:], 25, axis=0)  # 1 s still
    b = _min_jerk(0.03, 1.0, DT, start=a[-1])
    p = np.vstack([a, rest[1:], b[1:]])
    v = M.tip_speed(p, DT)
    assert M.idle_time_s(v, DT) == pytest.approx(1.0, abs=6 * DT)  # the pause, and the reaches' ends
    assert M.submovements(v, DT) == 2
    assert M.path_length_m(p) == pytest.approx(0.06, rel=1e-3)


def test_bimanual_correlation():
    t = np.linspace(0.0, 2.0, 200)
    v = 0.01 * (1 - np.cos(2 * np.pi * t))
    assert M.bimanual_correlation(v, 2 * v) == pytest.approx(1.0)
    assert M.bimanual_correlation(v, v.max() - v) == pytest.approx(-1.0)
    assert M.bimanual_correlation(v, np.zeros_like(v)) == 0.0


@pytest.mark.parametrize("bad, match", [
    (np.zeros((1, 3)), "n >= 2"), (np.zeros((5, 2)), r"\(n, 3\)"), (np.full((3, 3), np.nan), "non-finite"),
])
def test_bad_paths_are_refused_with_what_is_wrong(bad, match):
    with pytest.raises(ValueError, match=match):
        M.path_length_m(bad)


def test_bad_rates_and_still_profiles_are_refused():
    with pytest.raises(ValueError, match="sample period"):
        M.tip_speed(np.zeros((3, 3)), 0.0)
    with pytest.raises(ValueError, match="moves"):
        M.ldlj(np.zeros(10), DT)
    with pytest.raises(ValueError, match="moves"):
        M.sparc(np.zeros(10), DT)
