import math

import numpy as np
import pytest

from roboscope_gym.rcm.action import ACTION_DIM, ACTION_NAMES, ActionError, SpeedSetting, check_action, tip_basis


def test_valid_action_passes_unchanged():
    a = np.linspace(-1, 1, ACTION_DIM)
    out, notes = check_action(a)
    assert np.array_equal(out, a) and notes == []
    assert out is not a  # a copy: the caller's array is never modified


@pytest.mark.parametrize("bad, where", [(np.nan, "left.up_down (index 2)"), (np.inf, "left.up_down (index 2)")])
def test_non_finite_elements_are_named(bad, where):
    a = np.zeros(ACTION_DIM)
    a[2] = bad
    with pytest.raises(ActionError, match=r"left\.up_down \(index 2\)"):
        check_action(a)


@pytest.mark.parametrize("shape", [(9,), (11,), (2, 5), ()])
def test_wrong_shape_says_what_is_expected(shape):
    with pytest.raises(ActionError, match=r"shape \(10,\)"):
        check_action(np.zeros(shape))


def test_unreadable_action():
    with pytest.raises(ActionError, match="could not read"):
        check_action("forward")


def test_out_of_range_is_clipped_and_named():
    a = np.zeros(ACTION_DIM)
    a[7], a[9] = 1.5, -3.0
    out, notes = check_action(a)
    assert out[7] == 1.0 and out[9] == -1.0
    assert any(ACTION_NAMES[7] in n for n in notes) and any(ACTION_NAMES[9] in n for n in notes)
    with pytest.raises(ActionError, match="out of range"):
        check_action(a, strict=True)


def test_tip_basis_is_orthonormal(rng):
    for _ in range(20):
        axis = rng.normal(size=3)
        axis[2] = -abs(axis[2]) - 0.3  # a shaft through the top points down into the box
        axis /= np.linalg.norm(axis)
        B = tip_basis(axis)
        assert np.allclose(B.T @ B, np.eye(3), atol=1e-12)
        assert np.allclose(B[:, 0], axis)
        assert B[0, 1] > 0  # "right" has a positive box-x component
        assert abs(np.linalg.det(B)) == pytest.approx(1.0)  # (in, right, up = right x in)
    # a vertical shaft: in = down, right = +x, up = +y (away from the trainee)
    B = tip_basis(np.array([0.0, 0.0, -1.0]))
    assert np.allclose(B, [[0, 1, 0], [0, 0, 1], [-1, 0, 0]])


def test_speed_setting_steps_and_clamps():
    s = SpeedSetting(0.5)
    assert s.increase() == pytest.approx(0.6)
    for _ in range(20):
        s.increase()
    assert s.value == 1.0
    for _ in range(20):
        s.decrease()
    assert s.value == pytest.approx(0.1)
    with pytest.raises(ValueError, match=r"speed must be a number in \[0.1, 1.0\]"):
        s.set(math.nan)


def test_the_action_checks_small_kernels_match_numpy():
    """`kernels.max_abs` (the action check's and the controller's residual) is numpy's
    ``np.abs(x[:n]).max()`` exactly, NaN and inf included, over the first n elements only;
    `kernels.lead_gap` is the 3-vector distance."""
    from roboscope_gym import kernels

    rng = np.random.default_rng(4)
    for _ in range(2000):
        x = rng.normal(size=10) * 10.0 ** rng.uniform(-8, 3)
        n = int(rng.integers(1, 11))
        if rng.random() < 0.1:
            x[rng.integers(10)] = rng.choice([np.nan, np.inf, -np.inf])
        want = float(np.abs(x[:n]).max())
        got = kernels.max_abs(x, n)
        assert got == want or (np.isnan(got) and np.isnan(want)), (x, n, got, want)
    a, b = rng.normal(size=3), rng.normal(size=3)
    assert kernels.lead_gap(a, b) == pytest.approx(np.linalg.norm(a - b), rel=1e-15)
    # an out-of-range or non-finite action still takes the checking path (clip note, or the error)
    big = np.zeros(10)
    big[3] = 1.5
    assert check_action(big)[1] and check_action(big)[0][3] == 1.0
    with pytest.raises(ActionError, match="non-finite"):
        check_action(np.full(10, np.nan))
