"""The time the speed limits allow: a lower bound on how fast a task can be done on this trainer.

`peg_transfer_time_bound` bounds the full FLS peg transfer (docs/fls.md, "The robot trainer's
yardstick") from the task's geometry (`tasks.peg_transfer.task`) and the tools' limits at the fastest
speed setting (`config.CommandScale`, `config.ToolConfig`). Whatever moves the tools, through the
shared command a tool tip goes no faster than the three tip rates together allow and changes its
velocity no faster than the command's ramp; the jaws close and open no faster than their rated
time. What the bound assumes, and so what it leaves out (each makes it lower, so it stays a bound):

- Each transfer's object path is the shortest the pegs allow: straight up until its underside clears
  its peg's top, across, and down until its centre is below the target peg's top (the task's test
  of "on the peg"), between the closest pegs of the two sides (70 mm apart); an object placed is
  taken to stay where it was let go (a return lift of half the ring's thickness).
- One object in the air at a time (our assumption; the expert works so): a transfer's grasp comes
  after the previous object is on its peg. Within a transfer the object is at rest at each grasp and
  release; the bound times its whole path as one rest-to-rest move (not stopping at the hand-off,
  where a real transfer must), which is never slower than two.
- Counted besides: the 90 degree roll the jaws need before the first grasp (the fins are thin across
  y, the jaws close across x at home), and at the turn of a round trip the taker's move to another
  object on its side (fin to fin, at least one peg pitch). Not counted: every other move of an empty
  tool (it may overlap the other tool's work), the first approach, and any margin.
"""

from __future__ import annotations

import math

from roboscope_gym.config import DEFAULT, RoboScopeConfig
from roboscope_gym.rcm.target import JAW_SQUEEZE
from roboscope_gym.tasks.peg_transfer.task import FIN_HALF, LEFT_PEGS, PEG_HEIGHT, RIGHT_PEGS, RING_THICK


def rest_to_rest_time(length: float, v_max: float, a_max: float) -> float:
    """Shortest time (s) to go `length` (m) from rest to rest at speeds up to `v_max` (m/s) and
    accelerations up to `a_max` (m/s^2): a triangular speed profile when the move is too short to
    reach `v_max`, a trapezoid otherwise."""
    if length <= 0.0:
        return 0.0
    if length < v_max * v_max / a_max:
        return 2.0 * math.sqrt(length / a_max)
    return length / v_max + v_max / a_max


def jaw_stroke_to_grip(cfg: RoboScopeConfig = DEFAULT, clearance: float = 0.0005) -> float:
    """Fraction of the jaws' full stroke (closed with squeeze to fully open, `ToolConfig.jaw_open`)
    a grasp or a release needs: between the jaw tips closed on a fin and the tips `clearance` (m)
    clear of it on each side (our choice: the 0.5 mm to which the expert places a tip)."""
    L = cfg.tool.jaw_length
    closed = math.asin(FIN_HALF[1] / L)  # rad per jaw: the tips touch the fin
    clear = math.asin((FIN_HALF[1] + clearance) / L)
    return (clear - closed) / (cfg.tool.jaw_open - JAW_SQUEEZE)


def peg_transfer_time_bound(cfg: RoboScopeConfig = DEFAULT, n_objects: int = 6, round_trip: bool = True,
                            jaw_stroke: float | None = None) -> dict:
    """A lower bound (s) on the peg transfer's time on this trainer, and its parts (module
    docstring). `jaw_stroke`: the fraction of the jaws' full stroke each grasp and release takes
    (None: `jaw_stroke_to_grip`, what a fin needs; 1.0: fully open to closed each time)."""
    if not 1 <= n_objects <= 6:
        raise ValueError(f"n_objects must be 1 to 6, got {n_objects}")
    s, tool = cfg.command, cfg.tool
    # the tip: each of the three command axes at most the linear rate (the lateral ones are capped by
    # the pivot rate too, which only lowers them), so the speed is at most sqrt(3) x the linear rate
    v = math.sqrt(3.0) * s.linear * s.speed_max
    a = s.linear_accel
    stroke = jaw_stroke_to_grip(cfg) if jaw_stroke is None else float(jaw_stroke)
    jaw = stroke * tool.jaw_close_time  # s per grasp or release
    across = min(math.dist(p, q) for p in LEFT_PEGS for q in RIGHT_PEGS)  # m, the closest pegs
    place = RING_THICK / 2  # m: the centre from the underside on the peg's top to below the top
    path_out = PEG_HEIGHT + across + place  # from the board (the start), up, across, onto the peg
    path_back = RING_THICK / 2 + across + place  # from where the object was left
    pitch = min(math.dist(p, q) for p in RIGHT_PEGS for q in RIGHT_PEGS if p != q)
    roll = math.pi / 2
    roll_in = roll / (s.roll * s.speed_max) + s.roll * s.speed_max / s.roll_accel  # it reaches full rate
    n_back = n_objects if round_trip else 0
    moves = n_objects * rest_to_rest_time(path_out, v, a) + n_back * rest_to_rest_time(path_back, v, a)
    jaws = 4 * jaw * (n_objects + n_back)  # the giver grips, the taker grips, the giver lets go, the taker lets go
    turn = rest_to_rest_time(pitch, v, a) if round_trip else 0.0
    total = roll_in + moves + jaws + turn
    return {
        "total_s": total,
        "roll_in_s": roll_in,
        "object_moves_s": moves,
        "jaws_s": jaws,
        "turnaround_s": turn,
        "transfers": n_objects + n_back,
        "tip_speed_max_m_s": v,
        "tip_accel_max_m_s2": a,
        "jaw_s_per_action": jaw,
        "path_out_m": path_out,
        "path_back_m": path_back,
    }
