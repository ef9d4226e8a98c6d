"""Issue 27, section 1: the shaft stays in its port, measured after every physics step.

Measured by `bench.probe.PhysicsProbe` from raw MuJoCo state (the shaft capsule against the port
site, `jnt_range`, `mj_contactForce` on the tool geoms), independent of the guard. The action
patterns are `bench.guard.patterns`' (the issue's families and the bench's own); the cases below
are the ones that failed before the fix (a hold froze a moving arm, the measured rules saw only the
end of each control tick, a shaft resting past the measured stop was stopped every tick), with
fewer steps than the bench's 2000 so the file runs in about two minutes on two cores.
"""

import numpy as np
import pytest

from roboscope_gym.bench.guard import RCM_GOAL, patterns, stress
from roboscope_gym.bench.probe import PhysicsProbe
from roboscope_gym.config import DEFAULT
from roboscope_gym.envs.base import RoboScopeEnv
from roboscope_gym.model.kinematics import ArmKinematics
from roboscope_gym.rcm.system import RCMSystem
from roboscope_gym.safety import SafetyRule
from roboscope_gym.safety.measured import MeasuredGuard

#: (task, pattern, steps): each broke a goal before the fix (measured with the probe)
CASES = [
    # the shaft 1.03 mm off its port after a tilt hold at speed; then 1.05 mm with nothing touching
    # it, from a 24 ms ramp's deceleration (82 rad/s^2: the servos lag unequally); 0.71 mm with the
    # 48 ms ramp put back on the pivot
    ("peg_transfer", "holds_25", 1000),
    ("target_reach", "huge_1e+300", 650),  # wrist 3 3.9 mrad past its limit; a force spike unreported
    ("pattern_trace", "holds_50", 1000),  # force spikes between the guard's samples unreported
    ("tissue_press", "holds_25", 1000),  # a force spike unreported
    ("tissue_press", "huge_1e+09", 1000),  # wrist 3 2.3 mrad past its limit
]


def _actions(pattern: str, steps: int) -> np.ndarray:
    return dict(patterns(np.random.default_rng(0), steps))[pattern]


@pytest.mark.parametrize(("task", "pattern", "steps"), CASES)
def test_every_physics_step_keeps_the_shaft_in_its_port_joints_in_range_and_every_excursion_reported(
        task, pattern, steps):
    r = stress(task, _actions(pattern, steps))
    assert r["physics_steps"] == r["ticks"] * 2, r  # two physics steps per 125 Hz tick, each sampled
    assert r["rcm_max_m"] <= RCM_GOAL, r
    assert r["joint_past_limit_max_rad"] <= 0.0, r
    assert r["unreported_over_limit"] == 0, r  # every physics step over 10 N: a tool_force clip or stop
    assert r["unreported_past_rcm_stop"] == 0, r  # every one past 0.8 mm: an rcm_measured event past it


def test_penalty_mode_never_locks_the_tools_in_place():
    """TissuePress under holds switched every 10 steps, safety_stop="penalty": a shaft came to rest
    past the measured stop and every step after was a stop (420 in a row before the fix)."""
    r = stress("tissue_press", _actions("holds_10", 1000), safety_stop="penalty")
    assert r["stopped_run_max"] <= 5, r
    assert r["unreported_past_rcm_stop"] == 0, r


def _off_pivot(kin, port, q, metres):
    """q with the left arm's base joint turned until its shaft is `metres` off its port."""
    from roboscope_gym.rcm import geometry as geo

    def err(dq):
        qq = q.copy()
        qq[0, 0] += dq
        R, p = kin.flange(qq[0])
        return geo.rcm_error(R, p, port)

    lo, hi = 0.0, 0.05
    for _ in range(60):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if err(mid) < metres else (lo, mid)
    out = q.copy()
    out[0, 0] += hi
    return out


def test_a_shaft_resting_past_the_measured_stop_is_stopped_once_then_free_to_move_out():
    kin = [ArmKinematics(a, DEFAULT) for a in ("left", "right")]
    ports = [DEFAULT.box.port_position(DEFAULT.mount(a).port) for a in ("left", "right")]
    g = MeasuredGuard(kin, ports, DEFAULT)
    home = np.array([DEFAULT.mount(a).home for a in ("left", "right")], float)
    no_force = np.zeros((2, 3))
    stop = DEFAULT.safety.rcm_measured_stop

    def level(err):
        q = _off_pivot(kin[0], ports[0], home, err)
        res = g.check(q, q, no_force)
        (e,) = [e for e in res.events if e.rule == "rcm_measured" and e.arm == "left"]
        return e.level, bool(res.stopped[0])

    assert level(stop + 0.02e-3) == ("stop", True)
    assert level(stop + 0.02e-3) == ("warn", False)  # resting there: reported, not stopped again
    assert level(stop + 0.01e-3) == ("warn", False)  # moving back out
    assert level(stop + 0.2e-3) == ("stop", True)  # worse: stopped again


class _HoldAt(SafetyRule):
    """Holds both arms from a given tick on (a stand-in for a tilt, collision or singularity hold)."""

    name = "hold_at_tick"

    def __init__(self, tick: int):
        self.tick = tick

    def check(self, ctx):
        if ctx.tick >= self.tick:
            ctx.report(self.name, "both", "stop", 0.0, 0.0, "held for the test")


def test_a_hold_decelerates_along_the_last_command_instead_of_freezing():
    system = RCMSystem(cfg=DEFAULT, rules=[_HoldAt(40)], collisions=False)
    system.reset()
    a = np.zeros(10)
    a[1] = a[6] = 1.0  # both tools sideways at full rate
    qs = [system.tick(a, speed=1.0).q for _ in range(40)]
    v = (qs[-1] - qs[-2]) / system.dt
    assert np.abs(v).max() > 0.05  # moving
    held = [system.tick(a, speed=1.0) for _ in range(5)]
    n = round(DEFAULT.control.stop_time / system.dt)  # (the ramp's ticks: 6 at 125 Hz)
    assert len(held) < n
    held += [system.tick(a, speed=1.0) for _ in range(n + 2 - len(held))]
    q_prev = qs[-1]
    for k, res in enumerate(held[:n], start=1):
        step = (res.q - q_prev) / system.dt
        # along the path, slowing linearly; each command put back on the pivot (`_on_pivot`), a
        # correction of tens of urad/s here
        assert np.allclose(step, v * max(0.0, 1 - k / n), atol=1e-3), k
        assert res.rcm_error.max() < 1e-6
        q_prev = res.q
    assert np.allclose(held[-1].q, held[n - 1].q)  # at rest once the ramp ended
    assert np.allclose(held[-1].qd, 0.0)


def test_a_hold_in_a_fast_swing_ramps_down_on_the_pivot():
    """The ramp goes on along the last joint velocity, a straight line in joint space that leaves
    the pivot by the path's curvature (0.55 mm of commanded RCM error in TissuePress under
    `huge_1e+09`, where the ramp was then abandoned for a freeze at speed); each ramp command is
    put back on the pivot (`RCMSystem._on_pivot`)."""
    system = RCMSystem(cfg=DEFAULT, rules=[_HoldAt(60)], collisions=False)
    system.reset()
    a = np.zeros(10)
    a[[0, 1, 2, 5, 6, 7]] = [-1.0, 1.0, 1.0, -1.0, -1.0, 1.0]  # out, sideways and up at full rate
    qs = [system.tick(a, speed=1.0).q for _ in range(60)]
    v = np.abs(qs[-1] - qs[-2]).max() / system.dt
    assert v > 0.3, v  # moving (rad/s)
    n = round(DEFAULT.control.stop_time / system.dt)
    held = [system.tick(a, speed=1.0) for _ in range(n + 2)]
    assert max(float(r.rcm_error.max()) for r in held) < 1e-6  # every ramp command on the pivot
    assert np.allclose(held[-1].qd, 0.0)  # and at rest


def test_info_reports_the_steps_worst_rcm_error_seen_at_every_physics_step():
    env = RoboScopeEnv("peg_transfer")
    rt = env.runtime
    probe = PhysicsProbe(rt.twin.model, rt.twin.data, env.cfg).attach(rt.twin)
    env.reset(seed=0)
    probe.take()
    below = 0
    for a in _actions("holds_25", 300):
        info = env.step(a)[-1]
        rows = probe.take()
        worst = rows[:, 0, :].max(axis=0)  # (2,) the probe's worst over the step's physics steps
        assert np.all(info["rcm_error"] >= worst - 2e-6), (info["rcm_error"], worst)
        below += int(np.any(info["rcm_error"] < worst - 1e-5))
    env.close()
    assert below == 0


def test_the_probe_reads_the_state_after_each_physics_step_and_changes_nothing():
    env = RoboScopeEnv("target_reach")
    env.reset(seed=0)
    plain = [env.step(np.full(10, 0.5))[0]["agent_pos"] for _ in range(20)]
    env2 = RoboScopeEnv("target_reach")
    rt = env2.runtime
    probe = PhysicsProbe(rt.twin.model, rt.twin.data, env2.cfg).attach(rt.twin)
    env2.reset(seed=0)
    probe.take()
    probed = [env2.step(np.full(10, 0.5))[0]["agent_pos"] for _ in range(20)]
    assert len(probe.take()) == 20 * rt.ticks_per_step * rt.twin.substeps
    np.testing.assert_array_equal(np.array(plain), np.array(probed))  # a witness, not a participant
    env.close()
    env2.close()
