"""The teleoperation loop: schedule, watchdog, latency bookkeeping, speed steps, tick slack jobs,
a held key driving a tool, and tick-exact replay."""

from __future__ import annotations

import numpy as np
import pytest

from roboscope_gym.envs.base import RoboScopeEnv
from roboscope_gym.rcm.action import IN_OUT, TOOL_DOF
from roboscope_gym.teleop.device import DeviceInput, InputDevice
from roboscope_gym.teleop.devices.keyboard import keys_to_action
from roboscope_gym.teleop.loop import SPEED_COLUMNS, STOP_COLUMN, TeleopLoop, replay_ticks


class FakeClock:
    """Time that passes only when the loop sleeps (and by `tick_cost` per tick's work)."""

    def __init__(self):
        self.t = 100.0

    def __call__(self) -> float:
        return self.t

    def sleep(self, dt: float) -> None:
        self.t += max(0.0, dt)


class Scripted(InputDevice):
    """Returns `action`; its samples stop being fresh after `freeze_after` polls until `thaw_after`."""

    name = "scripted"

    def __init__(self, clock, action, freeze_after=10**9, thaw_after=10**9, speed_steps=None, event_times=None):
        self.clock, self.action = clock, np.asarray(action, float)
        self.freeze_after, self.thaw_after = freeze_after, thaw_after
        self.polls, self.last_sample = 0, clock()
        self.speed_steps = speed_steps or {}
        self.event_times = event_times or {}

    def poll(self, view=None) -> DeviceInput:
        self.polls += 1
        if not (self.freeze_after <= self.polls < self.thaw_after):
            self.last_sample = self.clock()
        ev = self.event_times.get(self.polls, 0.0)
        steps = self.speed_steps.get(self.polls, (0, 0))
        return DeviceInput(self.action.copy(), self.last_sample, ev, speed_steps=steps)


@pytest.fixture(scope="module")
def env():
    e = RoboScopeEnv("trajectory_tracking")
    yield e
    e.close()


def _tip(env, k=0):
    return np.array(env.runtime.system.controllers[k].tip)


def test_watchdog_stops_both_tools_on_stale_input_and_resumes(env):
    env.reset(seed=0)
    clock = FakeClock()
    push_in = keys_to_action({"w", "i"})  # both tools in
    dev = Scripted(clock, push_in, freeze_after=60, thaw_after=100)
    loop = TeleopLoop(env, dev, realtime=True, clock=clock, sleep=clock.sleep)
    loop.start()
    tips = []
    for _ in range(140):
        cmd, _, _ = loop.tick()
        tips.append(np.concatenate([_tip(env, 0), _tip(env, 1)]))
    tips = np.array(tips)
    step = np.linalg.norm(np.diff(tips, axis=0), axis=1)
    # polls 60.. are stale (the last sample, poll 59, at 464 ms); the tick at 568 ms (poll 72) finds
    # it more than 100 ms old and stops both tools
    assert loop.stats.watchdog_stops == 1
    assert step[40:58].min() > 1e-5  # moving before
    stopped = step[75:98]
    assert stopped.max() < 1e-9  # not a ramp-down: stopped at once, and held
    assert step[105:].min() > 1e-6  # fresh input again: moving again
    assert loop.stats.jitter and max(loop.stats.jitter) == 0.0  # the fake clock is never late


def test_watchdog_flag_is_recorded_and_replayed(env):
    env.reset(seed=1)
    clock = FakeClock()
    dev = Scripted(clock, keys_to_action({"w", "d"}), freeze_after=20, thaw_after=40)
    loop = TeleopLoop(env, dev, realtime=True, clock=clock, sleep=clock.sleep)
    loop.start()
    frames = [loop.run_step() for _ in range(12)]
    flags = np.concatenate([f.tick_commands[:, STOP_COLUMN] for f in frames])
    # last fresh sample: poll 19 at 144 ms; poll 32 (index 31) at 248 ms finds it > 100 ms old
    assert flags.sum() == 1.0 and np.flatnonzero(flags)[0] == 31
    acts = np.concatenate([f.tick_commands[:, :10] for f in frames])
    assert np.all(acts[31:39] == 0.0) and np.all(acts[39:, 0] == 1.0)  # stale -> no command; fresh -> W again
    stops = [e for f in frames[6:7] for e in f.info["safety_events"] if e.rule == "watchdog"]
    assert len(stops) == 1 and stops[0].level == "stop" and stops[0].arm == "both"
    assert stops[0].tick == 31 and stops[0].value > 0.1 and stops[0].limit == 0.1  # its tick, the input's age
    env2 = RoboScopeEnv("trajectory_tracking")
    env2.reset(seed=1)
    err = max(np.abs(replay_ticks(env2, f.tick_commands)[0]["agent_pos"] - f.obs["agent_pos"]).max() for f in frames)
    env2.close()
    assert err == 0.0


def test_latency_is_measured_from_the_event_to_the_command(env):
    env.reset(seed=0)
    clock = FakeClock()
    t0 = clock()
    # an event stamped 3.1 ms after the loop started is first seen by the tick at 8 ms (poll 2)
    dev = Scripted(clock, np.zeros(10), event_times={2: t0 + 0.0031})
    loop = TeleopLoop(env, dev, realtime=True, clock=clock, sleep=clock.sleep)
    loop.start()
    for _ in range(5):
        loop.tick()
    assert loop.stats.latency == pytest.approx([0.008 - 0.0031])


def test_schedule_is_fixed_rate_and_overruns_are_not_bursts(env):
    env.reset(seed=0)
    clock = FakeClock()
    dev = Scripted(clock, np.zeros(10))
    loop = TeleopLoop(env, dev, realtime=True, clock=clock, sleep=clock.sleep)
    loop.start()
    starts = []
    for k in range(6):
        if k == 3:
            clock.t += 0.020  # a 20 ms stall (longer than two periods)
        loop.tick()
        starts.append(clock())
    gaps = np.diff(starts)
    assert gaps[:2] == pytest.approx([0.008, 0.008])
    assert loop.stats.overruns == 1
    assert gaps[3:] == pytest.approx([0.008, 0.008])  # re-anchored: no catch-up burst


def test_speed_steps_change_each_tools_speed_and_are_recorded(env):
    env.reset(seed=0)
    env.runtime.set_speed(0.5)
    clock = FakeClock()
    # the left tool's keys at polls 3, 4 and 8 (LCtrl, LCtrl, 3 x LAlt), the right tool's at 4 and 9
    dev = Scripted(clock, keys_to_action({"w", "i"}), speed_steps={3: (1, 0), 4: (1, 1), 8: (-3, 0), 9: (0, 9)})
    loop = TeleopLoop(env, dev, realtime=True, clock=clock, sleep=clock.sleep)
    loop.start()
    f1, f2 = loop.run_step(), loop.run_step()
    speeds = np.concatenate([f1.tick_commands[:, SPEED_COLUMNS], f2.tick_commands[:, SPEED_COLUMNS]])
    np.testing.assert_allclose(speeds[:, 0], np.float32([0.5, 0.5, 0.6, 0.7, 0.7, 0.7, 0.7, 0.4, 0.4, 0.4]), atol=1e-7)
    np.testing.assert_allclose(speeds[:, 1], np.float32([0.5, 0.5, 0.5, 0.6, 0.6, 0.6, 0.6, 0.6, 1.0, 1.0]), atol=1e-7)
    assert env.runtime.speeds == (np.float32(0.4), 1.0)  # the slider's range stops the right tool at 1.0
    env2 = RoboScopeEnv("trajectory_tracking")  # replay runs each tool at its recorded speed
    env2.reset(seed=0)
    replay_ticks(env2, f1.tick_commands)
    obs2 = replay_ticks(env2, f2.tick_commands)[0]
    assert env2.runtime.speeds == env.runtime.speeds and np.array_equal(obs2["agent_pos"], f2.obs["agent_pos"])
    env2.close()
    env.runtime.set_speed(1.0)


def test_recordings_from_before_per_tool_speeds_replay(env):
    """12-column tick commands (one speed for both tools) replay as 13 columns with that speed twice."""
    rng = np.random.default_rng(0)
    old = np.zeros((5, 12), np.float32)
    old[:, :10] = rng.uniform(-1, 1, (5, 10))
    old[:, 10] = 0.7
    new = np.concatenate([old[:, :10], old[:, 10:11], old[:, 10:11], old[:, 11:]], axis=1)
    out = []
    for rows in (old, new):
        env.reset(seed=4)
        out.append(replay_ticks(env, rows)[0]["agent_pos"])
    assert np.array_equal(out[0], out[1]) and env.runtime.speeds == (np.float32(0.7), np.float32(0.7))
    with pytest.raises(ValueError, match=r"tick commands must be \(ticks, 13\)"):
        replay_ticks(env, np.zeros((5, 11), np.float32))
    env.runtime.set_speed(1.0)


def test_jobs_run_in_the_slack_between_ticks(env):
    env.reset(seed=0)
    order: list[str] = []

    class Tracing(InputDevice):
        def poll(self, view=None):
            order.append("tick")
            return DeviceInput.idle()

        def feedback(self, forces):
            assert forces.shape == (2, 3)
            feedback.append(forces)

    feedback: list = []

    loop = TeleopLoop(env, Tracing(), realtime=False)
    loop.run_step([lambda: order.append("a"), lambda: order.append("b")])
    assert order == ["tick", "a", "tick", "b", "tick", "tick", "tick"]
    order.clear()
    loop.run_step([lambda i=i: order.append(str(i)) for i in range(6)])  # more jobs than slack
    assert order == ["tick", "0", "tick", "1", "tick", "2", "tick", "3", "tick", "4", "5"]
    assert len(feedback) == 10  # force feedback every tick


def test_a_held_key_moves_its_tool_along_the_shaft(env):
    env.reset(seed=0)
    clock = FakeClock()
    u = env
    axis0 = u.tool_axis(0)
    start = _tip(env, 0), _tip(env, 1)
    dev = Scripted(clock, keys_to_action({"w"}))  # W: left tool in
    loop = TeleopLoop(env, dev, realtime=True, clock=clock, sleep=clock.sleep)
    loop.start()
    for _ in range(10):
        loop.run_step()
    d0, d1 = _tip(env, 0) - start[0], _tip(env, 1) - start[1]
    assert np.linalg.norm(d1) < 1e-9  # the right tool did not move
    assert d0 @ axis0 > 0.005 and np.linalg.norm(d0 - (d0 @ axis0) * axis0) < 0.05 * np.linalg.norm(d0)
    assert keys_to_action({"w"})[IN_OUT] == 1.0 and keys_to_action({"i"})[TOOL_DOF + IN_OUT] == 1.0


def test_deferred_rendering_matches_rendering_at_the_time():
    env = RoboScopeEnv("peg_transfer", obs_type="pixels_agent_pos", image_size=(96, 128))
    env.reset(seed=2)
    for _ in range(3):
        env.step(keys_to_action({"w", "d", "i"}))
    now = env.observation()["pixels"]["endoscope"]
    state = env.scene_state()
    for _ in range(5):  # the simulation moves on
        env.step(keys_to_action({"w", "d", "i"}))
    later = env.observation()["pixels"]["endoscope"]
    again = env.render_scene(state)["endoscope"]
    env.close()
    assert np.abs(later.astype(int) - now).max() > 0  # the view did change
    np.testing.assert_array_equal(again, now)


def test_tool_forces_for_haptic_feedback_follow_the_contact():
    from roboscope_gym.tasks import make_expert

    env = RoboScopeEnv("tissue_press")
    expert = make_expert("tissue_press")
    obs, _ = env.reset(seed=0)
    expert.reset(env.view, env.task)
    assert np.all(env.runtime.tool_forces() == 0.0)  # nothing touched
    pressing = None
    for _ in range(160):
        obs, _, _, _, info = env.step(expert(env.view, env.task, obs))
        f = env.runtime.tool_forces()
        if np.linalg.norm(f[1]) > 3.0:
            pressing = f
            break
    env.close()
    assert pressing is not None, "the expert never pressed the foam"
    assert np.all(pressing[0] == 0.0)  # the left tool touches nothing
    assert pressing[1][2] > 0.8 * np.linalg.norm(pressing[1])  # the foam pushes the right tool up


def test_render_thread_gives_the_same_images_as_rendering_in_place():
    from roboscope_gym.recording.render_thread import RenderThread

    env = RoboScopeEnv("peg_transfer", obs_type="pixels_agent_pos", cameras=("endoscope", "overview"), image_size=(96, 128))
    env.reset(seed=3)
    states = []
    for _ in range(3):
        env.step(keys_to_action({"w", "l"}))
        states.append(env.scene_state())
    rt = RenderThread(env.model, env.cameras, env.image_size)
    try:
        for k, st in enumerate(states):
            rt.submit(k, st)
        for k in (2, 0, 1):  # picked up in any order
            got, ref = rt.result(k), env.render_scene(states[k])
            for cam in env.cameras:
                np.testing.assert_array_equal(got[cam], ref[cam])
        with pytest.raises(TimeoutError):
            rt.result(99, timeout=0.05)
    finally:
        rt.close()
        env.close()
    bad = RenderThread(env.model, ("no_such_camera",), (96, 128))
    bad.submit(0, states[0])
    with pytest.raises(RuntimeError, match="render thread failed"):
        bad.result(0)
    bad.close()


def test_a_job_that_is_not_ready_is_retried_in_the_next_slot(env):
    env.reset(seed=0)
    order: list[str] = []
    tries = {"n": 0}

    class Tracing(InputDevice):
        def poll(self, view=None):
            order.append("tick")
            return DeviceInput.idle()

    def waits_two_slots():
        tries["n"] += 1
        order.append(f"try{tries['n']}")
        return tries["n"] >= 3

    loop = TeleopLoop(env, Tracing(), realtime=False)
    loop.run_step([waits_two_slots, lambda: order.append("after")])
    assert order == ["tick", "try1", "tick", "try2", "tick", "try3", "tick", "after", "tick"]


def test_the_env_is_what_the_loop_needs(env):
    from roboscope_gym.teleop.protocol import TeleopEnv

    assert isinstance(env, TeleopEnv)  # every method and attribute the protocol lists

    class Half:  # an object that lacks most of it is not one
        cfg = env.cfg

    assert not isinstance(Half(), TeleopEnv)


def test_a_hold_that_begins_while_the_input_is_stale_is_an_event_of_its_own(env):
    """The remote console's emergency stop pressed while the watchdog has the tools stopped already:
    its stop event is not hidden behind the watchdog's (the panel shows it as the e-stop)."""
    env.reset(seed=0)
    clock = FakeClock()

    class Held(Scripted):
        def poll(self, view=None):
            inp = super().poll(view)
            if self.polls >= 50:
                inp.hold = "emergency stop pressed by the supervisor"
            return inp

    dev = Held(clock, keys_to_action({"w"}), freeze_after=20)  # stale from poll ~33 on
    loop = TeleopLoop(env, dev, realtime=True, clock=clock, sleep=clock.sleep)
    loop.start()
    events = []
    for _ in range(70):
        env.runtime.begin_step()
        loop.tick()
        events += [e for e in env.runtime.events if e.rule == "watchdog"]
    assert [e.message.split(";")[0] for e in events] == ["input 104 ms old (> 100 ms)",
                                                         "emergency stop pressed by the supervisor"]
