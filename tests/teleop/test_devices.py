"""Input devices: every mapping from raw device state to the shared action, and the device classes
against stand-ins (pygame under SDL's dummy video driver, a pty, fake pyOpenHaptics / pyspacemouse)."""

import math
import os
import sys
import time
import types

import numpy as np
import pytest

from roboscope_gym.config import TeleopConfig
from roboscope_gym.rcm.action import tip_basis
from roboscope_gym.teleop.device import END, NEXT, RERECORD, STOP, DeviceUnavailable, ToolView
from roboscope_gym.teleop.devices import DEVICES, make_device, register_device
from roboscope_gym.teleop.devices import gamepad as gp
from roboscope_gym.teleop.devices import keyboard as kbd
from roboscope_gym.teleop.devices import spacemouse as sm
from roboscope_gym.teleop.devices import touch as th
from roboscope_gym.teleop import window as win

# The system paper's Table I, written out independently of the module: key -> (index, sign)
TABLE_I = {
    "w": (0, 1), "s": (0, -1), "d": (1, 1), "a": (1, -1), "q": (2, 1), "e": (2, -1),
    "c": (3, 1), "x": (3, -1), "r": (4, 1), "f": (4, -1),
    "i": (5, 1), "k": (5, -1), "l": (6, 1), "j": (6, -1), "u": (7, 1), "o": (7, -1),
    "m": (8, 1), "n": (8, -1), "y": (9, 1), "h": (9, -1),
}
PAIRS = [("w", "s"), ("d", "a"), ("q", "e"), ("c", "x"), ("r", "f"),
         ("i", "k"), ("l", "j"), ("u", "o"), ("m", "n"), ("y", "h")]


def one_hot(i: int, v: float) -> np.ndarray:
    a = np.zeros(10)
    a[i] = v
    return a


# ---------------------------------------------------------------------------------------------
# keyboard: Table I
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("key", sorted(TABLE_I))
def test_table_i_key(key):
    i, s = TABLE_I[key]
    np.testing.assert_array_equal(kbd.keys_to_action({key}), one_hot(i, s))


def test_table_i_is_complete():
    assert set(kbd.MOTION_KEYS) == set(TABLE_I)
    assert {k: (i, int(s)) for k, (i, s) in kbd.MOTION_KEYS.items()} == TABLE_I
    # Table I's last row: each tool its own speed keys
    assert kbd.SPEED_KEYS == {"lctrl": (1, 0), "lalt": (-1, 0), "rctrl": (0, 1), "ralt": (0, -1)}
    from roboscope_gym.policies.assist import ASSIST_MODE, AUTHORITY_DOWN, AUTHORITY_UP

    assert kbd.EVENT_KEYS == {"right": NEXT, "left": RERECORD, "escape": END,  # LeRobot's recorder's keys (Esc: its stop is our END)
                              "f5": ASSIST_MODE, "f6": AUTHORITY_DOWN, "f7": AUTHORITY_UP}  # the assistance's


@pytest.mark.parametrize("plus,minus", PAIRS)
def test_pairs_cancel(plus, minus):
    np.testing.assert_array_equal(kbd.keys_to_action({plus, minus}), np.zeros(10))


def test_keys_combine_and_others_ignored():
    expected = np.zeros(10)
    expected[[0, 1, 5, 9]] = [1, -1, 1, -1]
    np.testing.assert_array_equal(kbd.keys_to_action({"w", "a", "i", "h", "z", "lctrl", "escape"}), expected)


def test_hold_and_release():
    st = kbd.KeyboardState()
    st.key_down("q", 1.0)
    st.pump(1.01)
    out = st.take()
    np.testing.assert_array_equal(out.action, one_hot(2, 1))
    assert (out.event_time, out.sample_time) == (1.0, 1.01)
    st.pump(1.5)
    np.testing.assert_array_equal(st.take().action, one_hot(2, 1))  # still held: continuous
    st.key_up("q", 2.0)
    st.pump(2.01)
    out = st.take()
    np.testing.assert_array_equal(out.action, np.zeros(10))
    assert out.event_time == 2.0


def test_speed_keys_step_once_per_press():
    st = kbd.KeyboardState()
    st.key_down("lctrl", 1.0)
    st.key_down("lctrl", 1.1)  # OS auto-repeat: not a new press
    out = st.take()
    assert out.speed_steps == (1, 0)  # the left tool's
    np.testing.assert_array_equal(out.action, np.zeros(10))
    assert out.event_time == 0.0  # speed keys do not change the action
    assert st.take().speed_steps == (0, 0)  # held, no new press
    st.key_up("lctrl", 1.2)
    st.key_down("lctrl", 1.3)
    st.key_down("rctrl", 1.3)
    assert st.take().speed_steps == (1, 1)
    st.key_down("lalt", 1.4)
    assert st.take().speed_steps == (-1, 0)
    st.key_down("ralt", 1.5)
    st.key_up("ralt", 1.6)
    st.key_down("ralt", 1.7)
    assert st.take().speed_steps == (0, -2)
    st.set_speed(1, 0.3)  # the on-screen slider: a setting outright, the newest counts
    st.set_speed(1, 0.8)
    out = st.take()
    assert out.speed_set == (None, 0.8) and st.take().speed_set == (None, None)


@pytest.mark.parametrize("key,event", [("right", NEXT), ("left", RERECORD), ("escape", END)])
def test_episode_keys(key, event):
    st = kbd.KeyboardState()
    st.key_down(key, 1.0)
    out = st.take()
    assert out.events == (event,)
    np.testing.assert_array_equal(out.action, np.zeros(10))
    assert st.take().events == ()


def test_release_all_and_reset():
    st = kbd.KeyboardState()
    for k in ("w", "l", "lctrl"):
        st.key_down(k, 1.0)
    st.release_all(2.0)
    out = st.take()
    np.testing.assert_array_equal(out.action, np.zeros(10))
    assert out.event_time == 2.0 and out.speed_steps == (1, 0)
    st.key_down("w", 3.0)
    st.key_down("right", 3.0)
    st.reset()
    out = st.take()
    np.testing.assert_array_equal(out.action, np.zeros(10))
    assert out.events == () and out.speed_steps == (0, 0)


# ---------------------------------------------------------------------------------------------
# terminal keyboard
# ---------------------------------------------------------------------------------------------


def test_terminal_hold_emulation():
    h = kbd.TerminalHold(first=0.6, repeat=0.12)
    assert h.feed("w", 0.0) is True
    assert h.expire(0.59) == [] and h.held() == {"w"}
    assert h.feed("w", 0.5) is False  # the first auto-repeat
    assert h.expire(0.61) == []  # held until 0.62 now
    assert h.feed("w", 0.54) is False
    assert h.expire(0.67) == [("w", pytest.approx(0.66))]
    assert h.held() == set()
    assert h.feed("w", 0.7) is True  # a new press after the hold ran out
    with pytest.raises(ValueError):
        kbd.TerminalHold(first=0.1, repeat=0.2)


def test_terminal_keys_hold_tap_and_release_time():
    tk = kbd.TerminalKeys(TeleopConfig(terminal_hold_first=0.6, terminal_hold_repeat=0.12))
    tk.feed("w", 0.0)
    out = tk.update(0.01)
    np.testing.assert_array_equal(out.action, one_hot(0, 1))
    assert (out.event_time, out.sample_time) == (0.0, 0.01)
    np.testing.assert_array_equal(tk.update(0.59).action, one_hot(0, 1))  # before the first repeat
    tk.feed("w", 0.55)
    tk.feed("w", 0.58)
    np.testing.assert_array_equal(tk.update(0.65).action, one_hot(0, 1))  # held to 0.70
    out = tk.update(0.71)
    np.testing.assert_array_equal(out.action, np.zeros(10))
    assert out.event_time == pytest.approx(0.70)  # released when the hold ran out
    # a tap moves for the first hold time, then stops
    tk.feed("d", 1.0)
    np.testing.assert_array_equal(tk.update(1.59).action, one_hot(1, 1))
    np.testing.assert_array_equal(tk.update(1.61).action, np.zeros(10))


def test_terminal_speed_and_events():
    tk = kbd.TerminalKeys(TeleopConfig(terminal_hold_first=0.6, terminal_hold_repeat=0.12))
    tk.feed("+", 2.0)
    assert tk.update(2.0).speed_steps == (1, 1)  # both tools
    tk.feed("+", 2.5)  # auto-repeat of a held '+': no step
    assert tk.update(2.5).speed_steps == (0, 0)
    tk.feed("+", 3.5)  # a new press
    tk.feed("=", 3.5)
    assert tk.update(3.5).speed_steps == (2, 2)
    tk.feed("-", 4.0)
    assert tk.update(4.0).speed_steps == (-1, -1)
    tk.feed("lctrl", 5.0)  # not a terminal speed key
    assert tk.update(5.0).speed_steps == (0, 0)
    tk.feed("]", 5.5)  # one tool at a time: ] [ the left, } { the right
    tk.feed("{", 5.5)
    assert tk.update(5.5).speed_steps == (1, -1)
    for key, ev in (("right", NEXT), ("left", RERECORD), ("escape", END)):
        tk.feed(key, 6.0)
        assert tk.update(6.0).events == (ev,)


def test_decode_terminal():
    assert kbd.decode_terminal("W\x1b[C\x1b[Dx\x1b\x1b[A+\x1bOC\x03=") == [
        "w", "right", "left", "x", "escape", "+", "right", "="]
    assert kbd.decode_terminal("\x1b[1;5C") == []  # Ctrl+Right: dropped, not "right"


def _poll_until(dev, pred, timeout=30.0):  # the bound a failing test waits (a busy machine is slow)
    t_end = time.perf_counter() + timeout
    while True:
        out = dev.poll()
        if pred(out) or time.perf_counter() > t_end:
            return out
        time.sleep(0.002)


def test_terminal_keyboard_on_a_pty_restores_the_terminal():
    termios = pytest.importorskip("termios")
    master, slave = os.openpty()
    try:
        before = termios.tcgetattr(slave)
        dev = kbd.TerminalKeyboard(stream=slave)
        with dev:
            assert termios.tcgetattr(slave)[3] & (termios.ECHO | termios.ICANON) == 0
            os.write(master, b"i")
            out = _poll_until(dev, lambda o: o.action.any())
            np.testing.assert_array_equal(out.action, one_hot(5, 1))
            os.write(master, b"\x1b[C")
            out = _poll_until(dev, lambda o: o.events)
            assert out.events == (NEXT,)
        assert termios.tcgetattr(slave) == before
        # restored when the block is left by an exception too
        with pytest.raises(KeyError):
            with kbd.TerminalKeyboard(stream=slave):
                raise KeyError("boom")
        assert termios.tcgetattr(slave) == before
    finally:
        os.close(master)
        os.close(slave)


def test_terminal_keyboard_needs_a_tty():
    r, w = os.pipe()
    try:
        with pytest.raises(DeviceUnavailable, match=r"not.*TTY|TTY.*piped|\(a TTY\)"):
            kbd.TerminalKeyboard(stream=r).open()
    finally:
        os.close(r)
        os.close(w)


# ---------------------------------------------------------------------------------------------
# Touch
# ---------------------------------------------------------------------------------------------

B1, B2 = th.HD_DEVICE_BUTTON_1, th.HD_DEVICE_BUTTON_2
CFG = TeleopConfig()  # dead zone 5 mm, gain 50 / m, roll dead zone 10 deg, full roll 45 deg past it
V = th.VERTICAL_BASIS  # in = box -z, right = box +x, up = box +y


def touch(pos_mm, roll_deg=0.0, buttons=0, t=0.0):
    return th.TouchState(np.array(pos_mm, dtype=float), math.radians(roll_deg), buttons, t)


ANCHOR = th.TouchAnchor(np.zeros(3), 0.0)


def cmd_of(pos, roll=0.0, buttons=0, basis=V, anchor=ANCHOR, cfg=CFG):
    return th.touch_to_tool_command(touch(pos, roll, buttons), anchor, basis, cfg)


def test_vertical_basis():
    np.testing.assert_allclose(V, [[0, 1, 0], [0, 0, 1], [-1, 0, 0]], atol=1e-15)


def test_touch_linear_dead_zone_scaling_and_saturation():
    for pos in ([4.0, 0, 0], [0, -4.9, 0], [2, 2, 2]):
        c, free = cmd_of(pos)
        np.testing.assert_array_equal(c, np.zeros(5))
        assert free is False
    c, _ = cmd_of([15.0, 0, 0])  # 10 mm past the dead zone * 50 / m = 0.5, to the right
    np.testing.assert_allclose(c, [0, 0.5, 0, 0, 0], atol=1e-12)
    c, _ = cmd_of([40.0, 0, 0])  # saturates at 1
    np.testing.assert_allclose(c, [0, 1, 0, 0, 0], atol=1e-12)
    c, _ = cmd_of([10.0, 0, 0], cfg=TeleopConfig(touch_rate_gain=100.0))  # motion scaling
    np.testing.assert_allclose(c, [0, 0.5, 0, 0, 0], atol=1e-12)


def test_touch_frame_mapping():
    c, _ = cmd_of([0, 0, -15.0])  # stylus pushed away from the user (dev -z) = box +y = up
    np.testing.assert_allclose(c, [0, 0, 0.5, 0, 0], atol=1e-12)
    c, _ = cmd_of([0, -15.0, 0])  # stylus down (dev -y) = box -z = in, for a vertical shaft
    np.testing.assert_allclose(c, [0.5, 0, 0, 0, 0], atol=1e-12)
    c, _ = cmd_of([-9.0, 12.0, 0])  # 15 mm: rate 0.5 along box (-0.6, 0, 0.8)
    np.testing.assert_allclose(c, [-0.4, -0.3, 0, 0, 0], atol=1e-12)


def test_touch_projects_on_the_tool_basis():
    axis = np.array([0.3, 0.2, -1.0])
    basis = tip_basis(axis / np.linalg.norm(axis))
    c, _ = cmd_of([0, -15.0, 0], basis=basis)  # box velocity 0.5 * (0, 0, -1)
    np.testing.assert_allclose(c[0:3], basis.T @ np.array([0, 0, -0.5]), atol=1e-12)
    assert np.linalg.norm(c[0:3]) == pytest.approx(0.5)
    assert c[3] == c[4] == 0.0


def test_touch_rotational_dead_zone():
    assert cmd_of([0, 0, 0], roll=9.0)[0][3] == 0.0
    assert cmd_of([0, 0, 0], roll=32.5)[0][3] == pytest.approx(0.5)  # 22.5 deg past it / 45
    assert cmd_of([0, 0, 0], roll=-32.5)[0][3] == pytest.approx(-0.5)
    assert cmd_of([0, 0, 0], roll=90.0)[0][3] == 1.0
    assert cmd_of([0, 0, 0], roll=32.5, cfg=TeleopConfig(touch_roll_sign=-1.0))[0][3] == pytest.approx(-0.5)
    # relative to the anchor's roll, wrapped across +-180 deg
    near_pi = th.TouchAnchor(np.zeros(3), math.radians(170.0))
    assert cmd_of([0, 0, 0], roll=-157.5, anchor=near_pi)[0][3] == pytest.approx(0.5)
    np.testing.assert_allclose(cmd_of([0, 0, 0], roll=32.5)[0], [0, 0, 0, 0.5, 0], atol=1e-12)


def test_touch_rotation_and_buttons_only_inside_the_dead_zone():
    c, _ = cmd_of([15.0, 0, 0], roll=32.5, buttons=B1)
    np.testing.assert_allclose(c, [0, 0.5, 0, 0, 0], atol=1e-12)
    c, _ = cmd_of([3.0, 0, 0], roll=32.5, buttons=B1)
    np.testing.assert_allclose(c, [0, 0, 0, 0.5, 1.0], atol=1e-12)


def test_touch_grasp_release_and_free_state():
    np.testing.assert_array_equal(cmd_of([0, 0, 0], buttons=B1)[0], [0, 0, 0, 0, 1])
    np.testing.assert_array_equal(cmd_of([0, 0, 0], buttons=B2)[0], [0, 0, 0, 0, -1])
    c, free = cmd_of([40.0, 0, 0], roll=90.0, buttons=B1 | B2)
    np.testing.assert_array_equal(c, np.zeros(5))
    assert free is True


def test_touch_tool_anchor_and_re_anchoring():
    tool = th.TouchTool(CFG)
    c, free = tool.step(touch([10.0, 0, 0], 20.0, t=0.0), V)  # first sample: the anchor
    np.testing.assert_array_equal(c, np.zeros(5))
    c, _ = tool.step(touch([25.0, 0, 0], 20.0, t=0.01), V)
    np.testing.assert_allclose(c, [0, 0.5, 0, 0, 0], atol=1e-12)
    # free state: the stylus moves and turns, nothing is commanded
    for t, x in ((0.02, 25.0), (0.5, 60.0), (0.9, 80.0)):
        c, free = tool.step(touch([x, 0, 0], 100.0, B1 | B2, t), V)
        np.testing.assert_array_equal(c, np.zeros(5))
        assert free is True
    c, free = tool.step(touch([80.0, 0, 0], 100.0, 0, 1.0), V)  # released: anchor here
    np.testing.assert_array_equal(c, np.zeros(5))
    assert free is False
    np.testing.assert_array_equal(tool.anchor.position, [80.0, 0, 0])
    assert tool.anchor.roll == pytest.approx(math.radians(100.0))
    c, _ = tool.step(touch([95.0, 0, 0], 100.0, 0, 1.01), V)
    np.testing.assert_allclose(c, [0, 0.5, 0, 0, 0], atol=1e-12)
    c, _ = tool.step(touch([80.0, 0, 0], 132.5, 0, 1.02), V)
    np.testing.assert_allclose(c, [0, 0, 0, 0.5, 0], atol=1e-12)
    tool.reset()
    c, _ = tool.step(touch([0.0, 0, 0], 0.0, 0, 2.0), V)
    np.testing.assert_array_equal(c, np.zeros(5))


def test_touch_tool_button_chords():
    tool = th.TouchTool(CFG)  # chord window 80 ms
    tool.step(touch([0, 0, 0], t=0.0), V)
    # a single button acts only once it has been alone for the chord window
    assert tool.step(touch([0, 0, 0], buttons=B1, t=1.00), V)[0][4] == 0.0
    assert tool.step(touch([0, 0, 0], buttons=B1, t=1.05), V)[0][4] == 0.0
    assert tool.step(touch([0, 0, 0], buttons=B1, t=1.08), V)[0][4] == 1.0
    tool.step(touch([0, 0, 0], t=1.2), V)
    # entering the free state one button at a time does not nudge the jaws
    assert tool.step(touch([0, 0, 0], buttons=B2, t=2.00), V)[0][4] == 0.0
    c, free = tool.step(touch([0, 0, 0], buttons=B1 | B2, t=2.03), V)
    assert free is True
    # leaving it one button at a time, slowly: no grasp until every button is up
    c, free = tool.step(touch([0, 0, 0], buttons=B1, t=3.0), V)
    assert free is False and c[4] == 0.0
    assert tool.step(touch([0, 0, 0], buttons=B1, t=3.5), V)[0][4] == 0.0
    tool.step(touch([0, 0, 0], buttons=0, t=3.6), V)
    assert tool.step(touch([0, 0, 0], buttons=B2, t=3.7), V)[0][4] == 0.0
    assert tool.step(touch([0, 0, 0], buttons=B2, t=3.8), V)[0][4] == -1.0


def test_contact_to_device_force():
    np.testing.assert_allclose(th.contact_to_device_force(np.array([0.2, 0, 0])), [0.1, 0, 0])
    np.testing.assert_allclose(th.contact_to_device_force(np.array([0, 1.0, 0])), [0, 0, -0.5])  # box y = dev -z
    np.testing.assert_allclose(th.contact_to_device_force(np.array([0, 0, 0.4])), [0, 0.2, 0])  # box z = dev y
    np.testing.assert_allclose(th.contact_to_device_force(np.array([0, 0, 10.0])), [0, 0.88, 0])  # clamped
    f = th.contact_to_device_force(np.array([30.0, 0, -40.0]))  # direction kept
    np.testing.assert_allclose(f, [0.88 * 0.6, -0.88 * 0.8, 0], atol=1e-12)
    peak = TeleopConfig(touch_force_limit=3.3, touch_force_scale=1.0)
    np.testing.assert_allclose(th.contact_to_device_force(np.array([10.0, 0, 0]), peak), [3.3, 0, 0])
    np.testing.assert_array_equal(th.contact_to_device_force(np.array([np.nan, 0, 0])), np.zeros(3))
    with pytest.raises(ValueError, match="touch_force_limit"):
        TeleopConfig(touch_force_limit=4.0)


class FakeHD:
    """Stands in for pyOpenHaptics.hd (the functions TouchDevice calls, same names and shapes)."""

    HANDLES = {"Left Device": 1, "Right Device": 2}

    def __init__(self):
        self.calls: list[tuple] = []
        self.current = None
        self.pose = {h: ([0.0, 0.0, 0.0], 0.0, 0) for h in self.HANDLES.values()}
        self.forces: dict[int, list[float]] = {}
        self.in_frame = None

    def init_device(self, name):
        self.calls.append(("init_device", name))
        h = self.HANDLES.get(name, th.HD_INVALID_HANDLE)
        self.current = h
        return h

    def make_current_device(self, h):
        self.current = h

    def enable_force(self):
        self.calls.append(("enable_force", self.current))

    def start_scheduler(self):
        self.calls.append(("start_scheduler",))

    def stop_scheduler(self):
        self.calls.append(("stop_scheduler",))

    def close_device(self, h):
        self.calls.append(("close_device", h))

    def begin_frame(self, h):
        assert self.in_frame is None and h == self.current
        self.in_frame = h

    def end_frame(self, h):
        assert self.in_frame == h
        self.in_frame = None

    def get_transform(self):  # column-major 4x4, translation in row 3 (mm)
        p = self.pose[self.current][0]
        return [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [p[0], p[1], p[2], 1]]

    def get_gimbals(self):
        return [0.0, 0.0, self.pose[self.current][1]]

    def get_buttons(self):
        return self.pose[self.current][2]

    def set_force(self, f):
        assert self.in_frame == self.current
        self.forces[self.current] = list(f)

    def get_error(self):
        return False


@pytest.fixture
def fake_openhaptics(monkeypatch):
    hd = FakeHD()
    scheduled = []
    cb_mod = types.SimpleNamespace(hdAsyncSheduler=scheduled.append)
    pkg = types.ModuleType("pyOpenHaptics")
    pkg.hd, pkg.hd_callback = hd, cb_mod
    monkeypatch.setitem(sys.modules, "pyOpenHaptics", pkg)
    monkeypatch.setitem(sys.modules, "pyOpenHaptics.hd", hd)
    monkeypatch.setitem(sys.modules, "pyOpenHaptics.hd_callback", cb_mod)
    return hd, scheduled


def test_touch_device_against_a_stand_in(fake_openhaptics):
    hd, scheduled = fake_openhaptics
    view = ToolView(basis=np.stack([V, V]), tips=np.zeros((2, 3)))
    dev = th.TouchDevice(devices=("Left Device", "Right Device"))
    dev.open()
    assert hd.calls == [("init_device", "Left Device"), ("enable_force", 1),
                        ("init_device", "Right Device"), ("enable_force", 2), ("start_scheduler",)]
    (cb,) = scheduled
    assert cb(None) == th.HD_CALLBACK_CONTINUE  # one servo tick: samples both styluses
    out = dev.poll(view)
    np.testing.assert_array_equal(out.action, np.zeros(10))
    assert out.clutch == (False, False) and out.sample_time > 0
    hd.pose[1] = ([15.0, 0.0, 0.0], 0.0, 0)  # left stylus 15 mm right
    hd.pose[2] = ([0.0, -15.0, 0.0], 0.0, 0)  # right stylus 15 mm down
    t0 = time.perf_counter()
    cb(None)
    out = dev.poll(view)
    expected = np.zeros(10)
    expected[1], expected[5] = 0.5, 0.5
    np.testing.assert_allclose(out.action, expected, atol=1e-12)
    assert out.sample_time >= t0 and out.event_time >= out.sample_time
    # force feedback, rendered in the device frame at the next servo tick
    dev.feedback(np.array([[0.0, 0.0, 10.0], [0.2, 0.0, 0.0]]))
    cb(None)
    np.testing.assert_allclose(hd.forces[1], [0, 0.88, 0], atol=1e-12)
    np.testing.assert_allclose(hd.forces[2], [0.1, 0, 0], atol=1e-12)
    # right stylus into the free state: its tool stops and its force is off
    hd.pose[2] = ([0.0, -15.0, 0.0], 0.0, B1 | B2)
    cb(None)
    out = dev.poll(view)
    assert out.clutch == (False, True)
    np.testing.assert_allclose(out.action, one_hot(1, 0.5), atol=1e-12)
    dev.feedback(np.array([[0.0, 0.0, 10.0], [0.2, 0.0, 0.0]]))
    cb(None)
    np.testing.assert_array_equal(hd.forces[2], [0, 0, 0])
    dev.close()
    assert hd.calls[-3:] == [("stop_scheduler",), ("close_device", 1), ("close_device", 2)]
    dev.close()  # idempotent
    assert hd.calls[-1] == ("close_device", 2)


def test_touch_device_single_stylus_on_the_right_tool(fake_openhaptics):
    hd, scheduled = fake_openhaptics
    dev = th.TouchDevice(devices=("Left Device",), tools=("right",))
    with dev:
        hd.pose[1] = ([0.0, 0.0, 0.0], 0.0, 0)
        scheduled[0](None)
        dev.poll()
        hd.pose[1] = ([0.0, 0.0, -40.0], 0.0, 0)
        scheduled[0](None)
        np.testing.assert_allclose(dev.poll().action, one_hot(7, 1.0), atol=1e-12)  # up, vertical shaft
    with pytest.raises(ValueError):
        th.TouchDevice(devices=("a", "b"), tools=("left", "left"))


def test_touch_device_unknown_name_releases_what_it_opened(fake_openhaptics):
    hd, _ = fake_openhaptics
    dev = th.TouchDevice(devices=("Left Device", "Phantom Omni"))
    with pytest.raises(DeviceUnavailable, match="'Phantom Omni' not found"):
        dev.open()
    assert ("close_device", 1) in hd.calls and ("start_scheduler",) not in hd.calls


def test_touch_without_the_library(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyOpenHaptics", None)  # import raises ImportError
    with pytest.raises(DeviceUnavailable) as e:
        th.TouchDevice().open()
    assert str(e.value).startswith(
        "3D Systems Touch needs the OpenHaptics SDK and `pip install roboscope-gym[touch]` "
        "(pyopenhaptics); the keyboard works without it")


def test_touch_without_the_sdk(monkeypatch):
    """pyopenhaptics installed but the OpenHaptics SDK missing: its import fails loading libHD.so."""

    class NoSDK:
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] == "pyOpenHaptics":
                raise OSError("libHD.so: cannot open shared object file: No such file or directory")

    monkeypatch.delitem(sys.modules, "pyOpenHaptics", raising=False)
    monkeypatch.setattr(sys, "meta_path", [NoSDK(), *sys.meta_path])
    with pytest.raises(DeviceUnavailable, match=r"OpenHaptics SDK.*\(OSError: libHD.so"):
        th.TouchDevice().open()


# ---------------------------------------------------------------------------------------------
# gamepad
# ---------------------------------------------------------------------------------------------

REST_AXES = [0.0, 0.0, -1.0, 0.0, 0.0, -1.0]
NO_BUTTONS = [0] * 11


def pad(axes=None, pressed=(), hat=(0, 0)):
    ax = list(REST_AXES)
    for i, v in (axes or {}).items():
        ax[i] = v
    b = list(NO_BUTTONS)
    for i in pressed:
        b[i] = 1
    return gp.gamepad_to_action(ax, b, [hat])


L = gp.XBOX_LINUX


@pytest.mark.parametrize("kwargs,index,value", [
    ({"axes": {L.left_x: 1.0}}, 1, 1.0),
    ({"axes": {L.left_x: -1.0}}, 1, -1.0),
    ({"axes": {L.left_y: -1.0}}, 2, 1.0),  # stick up = up
    ({"axes": {L.left_trigger: 1.0}}, 0, 1.0),
    ({"pressed": (L.lb,)}, 0, -1.0),
    ({"hat": (1, 0)}, 3, 1.0),
    ({"hat": (-1, 0)}, 3, -1.0),
    ({"hat": (0, 1)}, 4, 1.0),
    ({"hat": (0, -1)}, 4, -1.0),
    ({"axes": {L.right_x: 1.0}}, 6, 1.0),
    ({"axes": {L.right_y: 1.0}}, 7, -1.0),
    ({"axes": {L.right_trigger: 1.0}}, 5, 1.0),
    ({"pressed": (L.rb,)}, 5, -1.0),
    ({"pressed": (L.b,)}, 8, 1.0),
    ({"pressed": (L.x,)}, 8, -1.0),
    ({"pressed": (L.y,)}, 9, 1.0),
    ({"pressed": (L.a,)}, 9, -1.0),
])
def test_gamepad_layout(kwargs, index, value):
    np.testing.assert_allclose(pad(**kwargs), one_hot(index, value), atol=1e-12)


def test_gamepad_dead_zones_and_scaling():
    np.testing.assert_array_equal(pad(), np.zeros(10))  # at rest (triggers at -1)
    np.testing.assert_array_equal(pad({L.left_x: 0.1, L.left_y: 0.1}), np.zeros(10))  # r 0.14 < 0.15
    np.testing.assert_allclose(pad({L.left_x: 0.575}), one_hot(1, 0.5), atol=1e-12)  # (0.575-0.15)/0.85
    a = pad({L.right_x: 0.6, L.right_y: -0.8})  # full radius, direction kept
    np.testing.assert_allclose(a[6:8], [0.6, 0.8], atol=1e-12)
    np.testing.assert_array_equal(pad({L.left_trigger: -0.95}), np.zeros(10))  # 2.5 % < 5 % dead zone
    np.testing.assert_allclose(pad({L.left_trigger: 0.0}), one_hot(0, 0.45 / 0.95), atol=1e-12)
    np.testing.assert_allclose(pad({L.left_trigger: 1.0}, pressed=(L.lb,)), np.zeros(10), atol=1e-12)
    np.testing.assert_array_equal(gp.gamepad_to_action([], [], []), np.zeros(10))  # nothing reported


def test_gamepad_edges():
    up, b = [0] * 11, [0] * 11
    b[L.r3] = 1
    assert gp.gamepad_edges(up, b) == (1, ())
    assert gp.gamepad_edges(b, b) == (0, ())  # held: not a new press
    b2 = [0] * 11
    b2[L.l3] = b2[L.start] = b2[L.back] = b2[L.guide] = 1
    assert gp.gamepad_edges(up, b2) == (-1, (NEXT, RERECORD, END))


class FakeJoystick:
    def __init__(self, index):
        self.axes, self.buttons, self.hats = list(REST_AXES), [0] * 11, [(0, 0)]

    def init(self):
        pass

    def quit(self):
        pass

    def get_numaxes(self):
        return len(self.axes)

    def get_axis(self, i):
        return self.axes[i]

    def get_numbuttons(self):
        return len(self.buttons)

    def get_button(self, i):
        return self.buttons[i]

    def get_numhats(self):
        return len(self.hats)

    def get_hat(self, i):
        return self.hats[i]


@pytest.fixture
def dummy_video(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    import pygame

    yield pygame
    pygame.display.quit()
    win._open_windows = win._event_claims = 0  # a failed test must not leak into the next


def test_gamepad_device(dummy_video, monkeypatch):
    pygame = dummy_video
    monkeypatch.setattr(pygame.joystick, "get_count", lambda: 0)
    with pytest.raises(DeviceUnavailable, match="no gamepad 0"):
        gp.GamepadDevice().open()
    joys = []
    monkeypatch.setattr(pygame.joystick, "get_count", lambda: 1)
    monkeypatch.setattr(pygame.joystick, "Joystick", lambda i: joys.append(FakeJoystick(i)) or joys[-1])
    with gp.GamepadDevice() as dev:
        (j,) = joys
        out = dev.poll()
        np.testing.assert_array_equal(out.action, np.zeros(10))
        j.axes[L.left_x] = 1.0
        j.buttons[L.start] = j.buttons[L.r3] = 1
        out = dev.poll()
        np.testing.assert_array_equal(out.action, one_hot(1, 1.0))
        assert (out.speed_steps, out.events) == ((1, 1), (NEXT,))  # R3: both tools faster
        out = dev.poll()
        assert (out.speed_steps, out.events) == ((0, 0), ())
        monkeypatch.setattr(pygame.joystick, "get_count", lambda: 0)  # unplugged
        stale = dev.poll()
        np.testing.assert_array_equal(stale.action, np.zeros(10))
        assert stale.sample_time == out.sample_time  # no new sample: the watchdog will stop the tools


# ---------------------------------------------------------------------------------------------
# SpaceMouse
# ---------------------------------------------------------------------------------------------


def sm_state(x=0.0, y=0.0, z=0.0, roll=0.0, pitch=0.0, yaw=0.0, buttons=(0, 0)):
    return types.SimpleNamespace(t=0.0, x=x, y=y, z=z, roll=roll, pitch=pitch, yaw=yaw, buttons=list(buttons))


@pytest.mark.parametrize("kwargs,index,value", [
    ({"x": 1.0}, 1, 1.0),
    ({"x": -1.0}, 1, -1.0),
    ({"y": 1.0}, 2, 1.0),
    ({"z": -1.0}, 0, 1.0),  # push down = in
    ({"z": 1.0}, 0, -1.0),
    ({"yaw": 0.55}, 3, 0.5),  # (0.55 - 0.1) / 0.9
    ({"buttons": (1, 0)}, 4, 1.0),
    ({"buttons": (0, 1)}, 4, -1.0),
])
@pytest.mark.parametrize("tool,offset", [("left", 0), ("right", 5)])
def test_spacemouse_mapping(kwargs, index, value, tool, offset):
    np.testing.assert_allclose(sm.spacemouse_to_action(sm_state(**kwargs), tool), one_hot(offset + index, value),
                               atol=1e-12)


def test_spacemouse_dead_zone_and_ignored_axes():
    np.testing.assert_array_equal(sm.spacemouse_to_action(sm_state(x=0.1, y=-0.05, z=0.09, yaw=0.1)), np.zeros(10))
    np.testing.assert_array_equal(sm.spacemouse_to_action(sm_state(roll=1.0, pitch=1.0, buttons=(1, 1))), np.zeros(10))
    np.testing.assert_array_equal(sm.spacemouse_to_action(sm_state(buttons=())), np.zeros(10))
    cfg = TeleopConfig(spacemouse_roll_sign=-1.0)
    np.testing.assert_allclose(sm.spacemouse_to_action(sm_state(yaw=1.0), "left", cfg), one_hot(3, -1.0))
    with pytest.raises(ValueError, match="tool"):
        sm.spacemouse_to_action(sm_state(), "middle")


def _fake_pyspacemouse(monkeypatch, open_fn):
    mod = types.ModuleType("pyspacemouse")
    mod.open = open_fn
    monkeypatch.setitem(sys.modules, "pyspacemouse", mod)


def test_spacemouse_device(monkeypatch):
    class Dev:
        state = sm_state()
        closed = False

        def read(self):
            return self.state

        def close(self):
            self.closed = True

    d = Dev()
    _fake_pyspacemouse(monkeypatch, lambda **kw: d)
    with sm.SpaceMouseDevice(tool="right") as dev:
        np.testing.assert_array_equal(dev.poll().action, np.zeros(10))
        d.state = sm_state(x=1.0, buttons=(1, 0))
        t0 = time.perf_counter()
        out = dev.poll()
        expected = np.zeros(10)
        expected[6], expected[9] = 1.0, 1.0
        np.testing.assert_array_equal(out.action, expected)
        assert out.sample_time >= t0 and out.event_time == out.sample_time
    assert d.closed


def test_spacemouse_unavailable(monkeypatch):
    _fake_pyspacemouse(monkeypatch, lambda **kw: None)  # 1.x: None when no device
    with pytest.raises(DeviceUnavailable, match="no SpaceMouse found"):
        sm.SpaceMouseDevice().open()

    def raising(**kw):
        raise RuntimeError("No connected or supported devices found.")

    _fake_pyspacemouse(monkeypatch, raising)  # 2.x raises
    with pytest.raises(DeviceUnavailable, match="No connected or supported devices found"):
        sm.SpaceMouseDevice().open()
    monkeypatch.setitem(sys.modules, "pyspacemouse", None)
    with pytest.raises(DeviceUnavailable, match=r"pip install roboscope-gym\[spacemouse\]"):
        sm.SpaceMouseDevice().open()


# ---------------------------------------------------------------------------------------------
# make_device
# ---------------------------------------------------------------------------------------------


def test_make_device():
    assert type(make_device("keyboard")) is kbd.PygameKeyboard
    assert type(make_device("terminal")) is kbd.TerminalKeyboard
    assert type(make_device("touch", devices=("Default Device",))) is th.TouchDevice
    assert type(make_device("gamepad")) is gp.GamepadDevice
    dev = make_device(" SpaceMouse ", tool="right")
    assert type(dev) is sm.SpaceMouseDevice and dev.tool == "right"
    with pytest.raises(ValueError) as e:
        make_device("joystick")
    assert str(e.value) == ("unknown input device 'joystick'; choose one of: "
                            "keyboard, terminal, touch, gamepad, spacemouse")


def test_register_device(monkeypatch):
    monkeypatch.setitem(DEVICES, "dummy-test", lambda **kw: kbd.TerminalKeyboard(**kw))
    assert type(make_device("dummy-test")) is kbd.TerminalKeyboard
    monkeypatch.delitem(DEVICES, "dummy-test")
    register_device("dummy-test", "roboscope_gym.teleop.devices.gamepad:GamepadDevice")
    try:
        assert type(make_device("dummy-test")) is gp.GamepadDevice
    finally:
        del DEVICES["dummy-test"]


# ---------------------------------------------------------------------------------------------
# pygame keyboard and the window (SDL dummy video driver)
# ---------------------------------------------------------------------------------------------


def post_key(pygame, key, down=True):
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN if down else pygame.KEYUP, key=key, mod=0))


def test_pygame_keyboard_with_the_window(dummy_video):
    pygame = dummy_video
    window = win.OnsiteWindow(size=(160, 120))
    kb = kbd.PygameKeyboard(window=window)
    kb.open()
    assert window.is_open and win.events_claimed() and not window.pumps_events  # the keyboard pumps
    for key, (i, s) in TABLE_I.items():
        code = getattr(pygame, f"K_{key}")
        t0 = time.perf_counter()
        post_key(pygame, code)
        out = kb.poll()
        np.testing.assert_array_equal(out.action, one_hot(i, s), err_msg=key)
        assert t0 <= out.event_time <= out.sample_time
        post_key(pygame, code, down=False)
        np.testing.assert_array_equal(kb.poll().action, np.zeros(10), err_msg=key)
    post_key(pygame, pygame.K_u)
    post_key(pygame, pygame.K_o)
    np.testing.assert_array_equal(kb.poll().action, np.zeros(10))  # a pair cancels
    post_key(pygame, pygame.K_o, down=False)
    np.testing.assert_array_equal(kb.poll().action, one_hot(7, 1))
    pygame.event.post(pygame.event.Event(pygame.WINDOWFOCUSLOST))  # key-ups will not come
    np.testing.assert_array_equal(kb.poll().action, np.zeros(10))
    # speed keys: one step per press
    for code, step in ((pygame.K_LCTRL, (1, 0)), (pygame.K_LALT, (-1, 0)), (pygame.K_RCTRL, (0, 1)), (pygame.K_RALT, (0, -1))):
        post_key(pygame, code)
        assert kb.poll().speed_steps == step
        assert kb.poll().speed_steps == (0, 0)
        post_key(pygame, code, down=False)
        post_key(pygame, code)
        post_key(pygame, code, down=False)
        assert kb.poll().speed_steps == step
    for code, ev in ((pygame.K_RIGHT, NEXT), (pygame.K_LEFT, RERECORD), (pygame.K_ESCAPE, END)):
        post_key(pygame, code)
        post_key(pygame, code, down=False)
        out = kb.poll()
        assert out.events == (ev,)
        np.testing.assert_array_equal(out.action, np.zeros(10))
    pygame.event.post(pygame.event.Event(pygame.QUIT))
    assert kb.poll().events == (STOP,) and window.quit_requested
    window.show({"endoscope": np.zeros((30, 40, 3), np.uint8)}, {"speeds": (0.5, 0.5)})  # draws beside the keyboard
    kb.close()
    assert window.is_open and window.pumps_events and not win.events_claimed()  # not the keyboard's window
    window.close()
    assert not pygame.display.get_init()


def test_pygame_keyboard_opens_its_own_window(dummy_video):
    pygame = dummy_video
    with kbd.PygameKeyboard(size=(120, 90)) as kb:
        assert kb.window.is_open and kb.window.surface.get_size() == (120, 90)
        post_key(pygame, pygame.K_w)
        np.testing.assert_array_equal(kb.poll().action, one_hot(0, 1))
    assert kb.window is None and not pygame.display.get_init()


def test_pygame_keyboard_without_a_display(monkeypatch):
    import pygame

    pygame.display.quit()
    monkeypatch.setenv("SDL_VIDEODRIVER", "no_such_video_driver")
    with pytest.raises(DeviceUnavailable, match="--device terminal"):
        kbd.PygameKeyboard().open()
    with pytest.raises(win.DisplayUnavailable, match="no display"):
        win.OnsiteWindow().open()
    pygame.display.quit()


def test_window_draws_the_image_scaled(dummy_video):
    img = np.zeros((50, 100, 3), np.uint8)
    img[:, :50] = (255, 0, 0)
    img[:, 50:] = (0, 0, 255)
    with win.OnsiteWindow(size=(200, 100)) as w:
        w.show({"endoscope": img})
        s = w.surface
        assert tuple(s.get_at((50, 90)))[:3] == (255, 0, 0)
        assert tuple(s.get_at((150, 90)))[:3] == (0, 0, 255)
        sq = np.full((10, 10, 3), 200, np.uint8)  # square image: letterboxed, centred
        w.show({"a": sq})
        assert tuple(s.get_at((10, 50)))[:3] == (0, 0, 0)
        assert tuple(s.get_at((100, 50)))[:3] == (200, 200, 200)
        w.show({"a": sq, "b": np.full((10, 10, 3), 50, np.uint8)})  # two images side by side
        assert tuple(s.get_at((50, 50)))[:3] == (200, 200, 200)
        assert tuple(s.get_at((150, 50)))[:3] == (50, 50, 50)
        w.show({"endoscope": img}, {"rcm_error_mm": (0.01, 0.02), "safety": [("warn", "w1")]})
        assert tuple(s.get_at((150, 90)))[:3] == (0, 0, 255)  # the overlay stays top left
        with pytest.raises(ValueError, match="uint8"):
            w.show({"a": np.zeros((10, 10, 3))})


def test_window_stereo(dummy_video):
    left = np.full((20, 30, 3), 10, np.uint8)
    right = np.full((20, 30, 3), 240, np.uint8)
    sbs = win.stereo_side_by_side(left, right)
    assert sbs.shape == (20, 60, 3)
    np.testing.assert_array_equal(sbs[:, :30], left)
    np.testing.assert_array_equal(sbs[:, 30:], right)
    with pytest.raises(ValueError, match="same shape"):
        win.stereo_side_by_side(left, right[:, :20])
    with win.OnsiteWindow(size=(120, 40)) as w:
        w.show_stereo(left, right, {"speeds": (0.3, 0.3)})
        assert tuple(w.surface.get_at((30, 35)))[:3] == (10, 10, 10)
        assert tuple(w.surface.get_at((90, 35)))[:3] == (240, 240, 240)


def test_keyboard_beside_a_separate_window(dummy_video):
    """make_device("keyboard") and a OnsiteWindow made apart: one display, the keyboard gets the keys."""
    pygame = dummy_video
    view = win.OnsiteWindow(size=(100, 80))
    with kbd.PygameKeyboard() as kb:
        view.open()
        assert kb.window is not view and not view.pumps_events
        post_key(pygame, pygame.K_l)
        view.show({"a": np.zeros((8, 10, 3), np.uint8)})  # must not eat the key event
        np.testing.assert_array_equal(kb.poll().action, one_hot(6, 1))
    assert pygame.display.get_init() and view.pumps_events  # the view's display outlives the keyboard
    view.show({"a": np.zeros((8, 10, 3), np.uint8)})
    view.close()
    assert not pygame.display.get_init()


def test_window_pumps_when_no_keyboard_does(dummy_video):
    pygame = dummy_video
    with win.OnsiteWindow(size=(80, 60)) as w:
        assert w.pump_events is True
        pygame.event.post(pygame.event.Event(pygame.QUIT))
        w.show({"a": np.zeros((6, 8, 3), np.uint8)})
        assert w.quit_requested


def test_overlay_lines():
    lines = win.overlay_lines({
        "episode": 3, "time": 12.345, "speeds": (0.5, 0.8), "rcm_error_mm": (0.0123, 0.2),
        "progress": 0.25, "metrics": {"pegs": 2, "errors": 0.5},
        "safety": [("stop", "stop rcm (left): off the port"), ("clip", "c"), ("warn", "stop-looking warning text"),
                   ("warn", "d"), ("warn", "e")],
        "help": ["W/S in/out"], "fps": 25.0,
    }, max_warnings=4)
    assert [t for t, _ in lines] == [
        "episode 3   t 12.3 s", "speed  L 0.5  R 0.8", "RCM error  L 0.012 mm  R 0.200 mm", "progress 25 %",
        "pegs 2   errors 0.5", "fps: 25", "! stop rcm (left): off the port", "! c", "! stop-looking warning text", "! d",
        "W/S in/out"]
    # coloured by the event's level, not by its words
    assert [c for _, c in lines[6:10]] == [win.RED, win.ORANGE, win.YELLOW, win.YELLOW] and lines[-1][1] == win.GREY
    assert win.overlay_lines(None) == []


def test_safety_panel_holds_events_by_level_and_counts_repeats():
    from roboscope_gym.safety import SafetyEvent

    p = win.SafetyPanel(hold_s=2.0, stop_hold_s=5.0)
    warn = SafetyEvent("rcm", "left", "warn", 6e-4, 5e-4, "shaft 0.6 mm off its port")
    stop = SafetyEvent("collision", "both", "stop", 1e-3, 2e-3, "arms 1 mm apart")
    p.add([warn], 0.0)
    p.add([warn, stop], 0.04)  # the next frame: the warning again, and a stop
    assert p.lines(0.05) == [("stop", "stop collision (both): arms 1 mm apart"),
                             ("warn", "warn rcm (left) x2: shaft 0.6 mm off its port")]
    assert p.lines(3.0) == [("stop", "stop collision (both): arms 1 mm apart")]  # the stop stays longer
    assert p.lines(6.0) == []
    p.add([warn], 7.0)  # a new streak counts from one
    assert p.lines(7.0) == [("warn", "warn rcm (left): shaft 0.6 mm off its port")]


def test_a_key_held_into_a_port_limit_is_said_in_the_trainees_words():
    """Holding D at the start reaches the left tool's tilt limit in under a second; the panel said
    "clip reach (left) x21: tip target kept inside the tilt limit"."""
    import numpy as np

    from roboscope_gym.envs.base import RoboScopeEnv

    env = RoboScopeEnv("target_touch", obs_type="state", cameras=())
    env.reset(seed=0)
    a = np.zeros(env.action_space.shape, np.float32)
    a[1] = 1.0  # D: the left tool to the right, held
    p = win.SafetyPanel()
    for k in range(50):
        p.add(env.step(a)[4]["safety_events"], k * env.dt)
    env.close()
    lines = [text for _, text in p.lines(49 * env.dt)]
    assert any(t.startswith("left tool at its tilt limit: it goes no further that way x") for t in lines), lines
    assert not any("tip target" in t for t in lines)


def test_window_speed_sliders_set_each_tools_speed(dummy_video):
    pygame = dummy_video
    with win.OnsiteWindow(size=(400, 200)) as w:
        img = np.zeros((20, 30, 3), np.uint8)
        w.show({"endoscope": img}, {"speeds": (0.5, 1.0)})
        (t0, (x0, y0, w0, h0)), (t1, (x1, y1, w1, h1)) = w._sliders
        assert (t0, t1) == (0, 1) and y0 >= 200 - w.SLIDER_STRIP and x1 >= 200  # left half, right half, bottom
        assert w.slider_value((x0, y0 + h0 // 2)) == (0, 0.1) and w.slider_value((x0 + w0, y0 + 5)) == (0, 1.0)
        assert w.slider_value((10, 10)) is None  # on the image, not a slider
        # a click on the right slider's middle, then a drag to its left end: the latest counts
        pygame.event.post(pygame.event.Event(pygame.MOUSEBUTTONDOWN, pos=(x1 + w1 // 2, y1 + h1 // 2), button=1))
        pygame.event.post(pygame.event.Event(pygame.MOUSEMOTION, pos=(x1 - 50, y1 + h1 // 2), buttons=(1, 0, 0), rel=(0, 0)))
        pygame.event.post(pygame.event.Event(pygame.MOUSEBUTTONUP, pos=(x1 - 50, y1 + h1 // 2), button=1))
        w.pump()
        assert w.take_speed_requests() == [(1, 0.1)] and w.take_speed_requests() == []
        # the slider is drawn where the speed is: its knob's yellow at the 0.5 position of the left one
        knob = (int(x0 + (0.5 - 0.1) / 0.9 * w0), y0 + h0 // 2)
        assert tuple(w.surface.get_at(knob))[:3] == win.YELLOW


def test_keyboard_reads_the_window_sliders_while_it_reads_the_events(dummy_video):
    pygame = dummy_video
    with win.OnsiteWindow(size=(400, 200)) as w, kbd.PygameKeyboard(window=w) as kb:
        w.show({"endoscope": np.zeros((20, 30, 3), np.uint8)}, {"speeds": (0.5, 0.5)})
        assert not w.pumps_events  # the keyboard has the queue
        (_, (x0, y0, w0, h0)), _ = w._sliders
        pygame.event.post(pygame.event.Event(pygame.MOUSEBUTTONDOWN, pos=(x0 + w0, y0 + h0 // 2), button=1))
        out = kb.poll()
        assert out.speed_set == (1.0, None) and kb.poll().speed_set == (None, None)


def test_the_overlay_names_metrics_in_words_and_units():
    """The HUD read `targets_touched 0 peak_floor_force_N 0 path_length_m 4.32e-07`: developer names."""
    from roboscope_gym.teleop.window import metric_text, overlay_lines

    assert metric_text("peak_floor_force_N", 0.0) == "peak floor force 0.0 N"
    assert metric_text("path_length_m", 4.32e-07) == "path length 0.0 mm"
    assert metric_text("path_length_m", 0.4321) == "path length 0.43 m"
    assert metric_text("targets_touched", 2.0) == "targets touched 2"
    assert metric_text("coverage", 0.254) == "coverage 25 %"
    assert metric_text("tracking_rmse_m", float("nan")) == "tracking rmse -"
    text = " ".join(t for t, _ in overlay_lines(
        {"metrics": {"targets_touched": 0.0, "peak_floor_force_N": 0.0, "path_length_m": 4.32e-07},
         "instruction": "Touch each target."}))
    assert "targets touched 0   peak floor force 0.0 N   path length 0.0 mm" in text and "Touch each target." in text
    assert "_" not in text
