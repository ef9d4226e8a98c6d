"""Every number with a unit, in one place.

Units: metres, radians, seconds, kilograms, newtons. Frames: ``world`` is the table frame (origin on
the table top at the centre of the training box's footprint, x to the trainee's right, y away from
the trainee, z up). The ``box`` frame is the world frame (the box sits at the origin, axis-aligned),
so box coordinates and world coordinates coincide; the code still names which one it means.

Sources are given next to each figure. The safety thresholds are data: `SafetyConfig` is what the
guard reads, and a user can pass another one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

# ---------------------------------------------------------------------------------------------
# UR3 (CB3) kinematics and limits
# ---------------------------------------------------------------------------------------------

#: UR's own joint names, in chain order.
JOINT_NAMES: tuple[str, ...] = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
ARM_NAMES: tuple[str, str] = ("left", "right")


@dataclass(frozen=True)
class DH:
    """Standard Denavit-Hartenberg table, T_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i) (m, rad)."""

    d: tuple[float, ...]
    a: tuple[float, ...]
    alpha: tuple[float, ...]


#: UR3 CB3, from UR's "Parameters for calculations of kinematics and dynamics" (docs/ur3.md).
UR3_DH = DH(
    d=(0.1519, 0.0, 0.0, 0.11235, 0.08535, 0.0819),
    a=(0.0, -0.24365, -0.21325, 0.0, 0.0, 0.0),
    alpha=(math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0),
)
#: Joint position limits (rad). UR allows +-2 pi on every joint; the elbow is limited to +-pi
#: (a common setting, and the only way to stop the forearm passing through the upper arm).
#: Wrist 3 may turn without limit on the robot; the twin keeps +-2 pi so roll stays unambiguous.
JOINT_LOWER = np.array([-2 * math.pi, -2 * math.pi, -math.pi, -2 * math.pi, -2 * math.pi, -2 * math.pi])
JOINT_UPPER = -JOINT_LOWER
#: Joint speed limits (rad/s): pi for base, shoulder, elbow; 2 pi for the wrists (UR3 user manual;
#: docs/ur3.md).
JOINT_SPEED_LIMIT = np.array([math.pi, math.pi, math.pi, 2 * math.pi, 2 * math.pi, 2 * math.pi])

#: Link masses (kg) and centres of mass in the DH frame of each link (m), UR3 CB3, from UR's
#: dynamics parameters page (docs/ur3.md). UR publishes no inertia tensors for the CB3: the twin uses solid
#: cylinders of the link's size (a named simplification).
UR3_LINK_MASS = (2.0, 3.42, 1.26, 0.8, 0.8, 0.35)
UR3_LINK_COM = (
    (0.0, -0.02, 0.0),
    (0.13, 0.0, 0.1157),
    (0.05, 0.0, 0.0238),
    (0.0, 0.0, 0.01),
    (0.0, 0.0, 0.01),
    (0.0, 0.0, -0.02),
)
#: Collision/visual radii of the link primitives (m), from the UR3's outer dimensions.
UR3_LINK_RADIUS = (0.045, 0.045, 0.038, 0.032, 0.032, 0.032)
UR3_PAYLOAD_MAX = 3.0  # kg

#: Reflected rotor inertia of each joint (kg m^2). Harmonic-drive joints with ratio ~101 make the
#: motor side dominate the inertia; values of this order are used for UR3 models in the
#: literature. They set how the simulated servo follows its commands.
UR3_ARMATURE = (0.35, 0.35, 0.2, 0.06, 0.06, 0.06)
UR3_JOINT_DAMPING = (1.0, 1.0, 0.6, 0.2, 0.2, 0.2)  # N m s / rad, joint friction


@dataclass(frozen=True)
class ServoConfig:
    """The simulated joint servo: PD with velocity feed-forward and model gravity compensation,
    which is how the UR controller follows servoJ targets. Bandwidth is set per joint from its
    inertia so every joint follows with the same time constant (m, rad, s)."""

    bandwidth_hz: float = 25.0
    damping_ratio: float = 1.0


# ---------------------------------------------------------------------------------------------
# The forceps end-effector (flange frame: z along the flange axis, away from the arm)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ToolConfig:
    """Laparoscopic forceps on the flange, as in the paper's final end-effector design: a housing
    with the jaw servo, a 5 mm shaft on the wrist-3 axis (so wrist 3 rolls the tool), and a
    double-action jaw at the end. Lengths along the flange z axis (m)."""

    housing_length: float = 0.06  # servo box, flange to shaft root
    housing_half_width: float = 0.025
    housing_mass: float = 0.30  # kg: servo, gears, 3D-printed housing
    shaft_length: float = 0.22  # shaft root to jaw hinge
    shaft_radius: float = 0.0025  # 5 mm instrument
    shaft_mass: float = 0.04  # kg: stainless tube
    jaw_length: float = 0.015  # hinge to jaw tip
    jaw_thickness: float = 0.0024  # m, each jaw's plate, hinge line to outer face
    jaw_width: float = 0.0044  # m, across the jaw
    jaw_mass: float = 0.004  # kg each
    jaw_open: float = 0.6  # rad per jaw, fully open (tip opening ~ 2 * 15 mm * sin 0.6 = 17 mm)
    jaw_torque: float = 0.06  # N m, servo torque limit at the jaw (~5 N at mid-jaw)
    jaw_kp: float = 1.0  # N m / rad, servo stiffness
    jaw_close_time: float = 0.5  # s, full open -> closed at full speed

    @property
    def shaft_root(self) -> float:
        return self.housing_length

    @property
    def hinge(self) -> float:
        return self.housing_length + self.shaft_length

    @property
    def tip_offset(self) -> float:
        """Flange origin to the TCP (the jaw tip, on the axis), m."""
        return self.hinge + self.jaw_length

    @property
    def jaw_reach(self) -> float:
        """Farthest any point of the jaws gets from the tip point (`tip_offset`, on the axis) at
        any opening up to `jaw_open` (m): the outer corner of a jaw's tip, fully open. What the
        tip target keeps from the box walls on top of its clearance."""
        phi = self.jaw_open
        along = self.jaw_length * (math.cos(phi) - 1.0) - self.jaw_thickness * math.sin(phi)
        out = self.jaw_length * math.sin(phi) + self.jaw_thickness * math.cos(phi)
        return math.sqrt(along * along + out * out + (self.jaw_width / 2) ** 2)

    @property
    def payload(self) -> float:
        return self.housing_mass + self.shaft_mass + 2 * self.jaw_mass


# ---------------------------------------------------------------------------------------------
# The training box and its ports (world = box frame)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class BoxConfig:
    """Laparoscopy training box: a 30 x 20 x 15 cm interior workspace (the paper), acrylic walls,
    a top plate with ports. Each port is an 8 mm hole in a thin rigid ring (the grommet); the
    5 mm shaft has 1.5 mm radial clearance in it."""

    interior: tuple[float, float, float] = (0.30, 0.20, 0.15)  # x, y, z extents, m
    wall: float = 0.005  # acrylic wall thickness, m
    top_thickness: float = 0.003  # top plate, m
    port_opening: float = 0.024  # square opening in the top plate around each port, m
    port_radius: float = 0.004  # 8 mm hole
    rim_thickness: float = 0.001  # grommet ring thickness (sets the tilt a shaft can take)
    rim_segments: int = 8  # octagonal hole, inscribed radius = port_radius (circumscribed 4.3 mm)
    #: Ports (x, y) on the top, m. The working ports sit either side of the centre line,
    #: the auxiliary ones further back, as on common FLS boxes.
    ports: tuple[tuple[str, float, float], ...] = (
        ("left", -0.05, -0.03),
        ("right", 0.05, -0.03),
        ("left_aux", -0.05, 0.05),
        ("right_aux", 0.05, 0.05),
    )

    @property
    def port_z(self) -> float:
        """Height of the pivot point: the centre of the rim ring, m."""
        return self.interior[2] + self.top_thickness - self.rim_thickness / 2

    def port_position(self, name: str) -> np.ndarray:
        for n, x, y in self.ports:
            if n == name:
                return np.array([x, y, self.port_z])
        raise KeyError(f"unknown port {name!r}; the box has {[p[0] for p in self.ports]}")

    @property
    def workspace_lo(self) -> np.ndarray:
        return np.array([-self.interior[0] / 2, -self.interior[1] / 2, 0.0])

    @property
    def workspace_hi(self) -> np.ndarray:
        return np.array([self.interior[0] / 2, self.interior[1] / 2, self.interior[2]])


# ---------------------------------------------------------------------------------------------
# Arm placement
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ArmMount:
    """Where an arm's base stands (world frame, m, rad), its port and its home configuration."""

    name: str
    base_pos: tuple[float, float, float]
    base_yaw: float
    port: str
    #: home joint configuration (rad): the tool through its port, tip 6 cm below the pivot
    home: tuple[float, ...]


# Bases stand behind the ports' line, either side of the box (x = +-0.30 m, y = +0.10 m), chosen by
# a reachability scan (`roboscope model reach`): from there each arm reaches 98 % of the in-cone
# workspace grid of its port; what it misses is the shallowest insertion tilted furthest away.
# `home` is the seed of the home configuration (tool through the port, tip 6 cm below the pivot,
# shaft tilted 20 degrees toward the arm, elbow up); `placement.home_configuration` refines it.
ARM_MOUNTS: tuple[ArmMount, ArmMount] = (
    ArmMount("left", (-0.30, 0.10, 0.0), 0.0, "left", (-0.119, -1.015, -1.83, -1.519, 1.611, -1.682)),
    ArmMount("right", (0.30, 0.10, 0.0), 0.0, "right", (0.119, -2.126, 1.83, -1.623, -1.611, 1.682)),
)

# ---------------------------------------------------------------------------------------------
# Commands and control
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CommandScale:
    """Physical rates of a full-scale (|a| = 1) tool command at speed setting 1.0."""

    linear: float = 0.03  # m/s of the tool tip
    pivot_rate: float = 0.5  # rad/s: lateral tip speed is at most this times the insertion depth
    roll: float = 1.5  # rad/s about the shaft
    #: command ramps: a key press reaches full rate in rate / accel seconds (0.15 s for the tip at
    #: speed 0.5); smooth starts and stops keep the servos on the pivot
    linear_accel: float = 0.1  # m/s^2
    roll_accel: float = 10.0  # rad/s^2
    speed_min: float = 0.1  # the speed slider's range (the paper's speed keys step it)
    speed_max: float = 1.0
    speed_step: float = 0.1
    speed_default: float = 0.5


@dataclass(frozen=True)
class ControlConfig:
    """RCM control loop settings. The two rates are the one clock everything derives from: the
    control period (`dt`), the environment step (`env_dt`), the ticks per step, the recording's
    frames per second and every episode's step limit (a cut-off in seconds times `env_rate_hz`)."""

    rate_hz: float = 125.0  # control ticks per second: UR3 CB3's servoJ rate; the e-Series runs 500 Hz
    env_rate_hz: float = 25.0  # environment steps per second (= recorded frames per second)
    min_insertion: float = 0.02  # m of shaft beyond the pivot: jaws stay inside the box
    max_insertion: float = 0.205  # m: keeps the housing 3 cm above the port
    max_tilt: float = math.radians(40.0)  # shaft angle from vertical the port ring lets through
    #: m of clearance the tip target keeps from the box: from the walls this plus the jaws'
    #: reach (`ToolConfig.jaw_reach`, so not even fully open jaws touch a wall); from the floor
    #: this alone, so the jaws may rest on it (TargetTouch touches the floor; how hard they may
    #: press is the measured force rule's business, `SafetyConfig.force_*`)
    workspace_margin: float = 0.001
    #: the floor approach: within this height (m) above its lowest allowed point the tip target
    #: descends no faster than `floor_approach_speed` (m/s), so rigid jaws meeting the rigid
    #: floor press little before the measured force rule (one control period later) can act
    floor_approach_zone: float = 0.005
    floor_approach_speed: float = 0.005
    #: rad the roll target keeps wrist 3 from its joint limits (beyond the guard's warn margin)
    roll_clearance: float = math.radians(5.0)
    max_lead: float = 0.002  # m the tip target may run ahead of the commanded tip (anti-windup)
    #: s over which a held arm's command decelerates to rest along its last motion (`RCMSystem`'s
    #: braking ramp, as UR's servoStop/stopJ decelerate instead of freezing at speed): six 125 Hz
    #: ticks. Over three (24 ms) a joint at 2 rad/s decelerated at 82 rad/s^2, four times the
    #: commands' `joint_accel`, and the servos' unequal lag left a shaft 1.05 mm off its port with
    #: nothing touching it (PegTransfer, bench guard holds_25; docs/safety.md)
    stop_time: float = 0.048
    #: improved controller
    catch_up_speed: float = 0.04  # m/s: a tip left behind its target (after a hold) returns no faster
    catch_up_roll: float = 2.0  # rad/s, likewise for roll
    newton_tol: float = 2e-7  # m: a second Newton step runs when the residual exceeds this
    damping_max: float = 0.02  # m, the damping of damped least squares deep in a singularity
    singular_margin: float = 0.25  # normalized singularity factor where damping and slowing start
    speed_fraction: float = 0.9  # of the UR joint speed limits the controller may use
    #: rad/s, the controller's speed limit of the five joints that move the shaft (base to wrist 2;
    #: wrist 3 rolls the tool about it). The scripted experts use at most 0.87 rad/s; at the edge of
    #: the reach under full-rate commands they reached 2.5 rad/s, where the servos' lag alone put
    #: the shaft 0.5 mm off its port and a hold's ramp 1.16 mm (bench guard, docs/safety.md)
    shaft_joint_speed: float = 1.2
    joint_accel: float = 20.0  # rad/s^2, joint acceleration limit of the commands
    roll_weight: float = 0.05  # m per rad: weight of the roll row against the tip rows
    rcm_weight: float = 100.0  # RCM rows over tip rows in the bounded QP (joint-limit case)

    def __post_init__(self) -> None:
        check_rates(self.rate_hz, self.env_rate_hz)

    @property
    def dt(self) -> float:
        """Control period (s)."""
        return 1.0 / self.rate_hz

    @property
    def env_dt(self) -> float:
        """Environment step (s)."""
        return 1.0 / self.env_rate_hz

    @property
    def ticks_per_step(self) -> int:
        """Control ticks per environment step."""
        return round(self.rate_hz / self.env_rate_hz)

    @property
    def fps(self) -> int:
        """Environment steps (recorded frames) per second, as the whole number LeRobot and
        Gymnasium's `render_fps` need."""
        return round(self.env_rate_hz)


def check_rates(control_hz, env_hz) -> None:
    """The control rate and the environment rate, or a ValueError that says what is wrong: both
    positive numbers, the environment rate a whole number of steps per second (it is the
    recording's fps), the control rate a whole multiple of it (each step is whole control ticks)."""
    for name, v in (("control rate (control_rate_hz)", control_hz), ("env rate (env_rate_hz)", env_hz)):
        if (isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating) or not math.isfinite(v)
                or v <= 0):
            raise ValueError(f"{name} must be a positive number of Hz, got {v!r}")
    if abs(env_hz - round(env_hz)) > 1e-9:
        raise ValueError(f"env rate {env_hz} Hz must be a whole number of steps per second (it is the recording's fps)")
    ticks = control_hz / env_hz
    if ticks < 1 - 1e-9 or abs(ticks - round(ticks)) > 1e-9:
        raise ValueError(f"control rate {control_hz} Hz must be a whole multiple of the env rate {env_hz} Hz "
                         f"(each environment step is a whole number of control ticks)")


@dataclass(frozen=True)
class SafetyConfig:
    """Thresholds of the safety guard (the paper's list). `warn` reports; `stop` refuses."""

    rcm_warn: float = 0.0005  # m; the shaft has 1.5 mm radial clearance in the port
    rcm_stop: float = 0.0012  # m
    joint_limit_margin: float = math.radians(3.0)  # warn this close to a joint limit
    speed_limit_fraction: float = 1.0  # of the UR joint speed limits
    singular_warn: float = 0.05  # normalized factor (see safety.singularity)
    singular_stop: float = 0.015
    collision_warn: float = 0.010  # m, distance between bodies that should never touch
    collision_stop: float = 0.005  # m: the actual arm may lag its command by a few mm (docs/safety.md)
    reach_margin: float = 0.001  # m outside the box workspace before the tip is refused
    #: rad past `control.max_tilt` before a command is refused (safety.rules.tilt): at 41 deg the
    #: shaft still fits the hole with 0.26 mm to spare; at 48 deg it jams on both sides
    tilt_margin: float = math.radians(1.0)
    # --- the measured state (safety.measured), judged one control period after each command ---
    #: m, the actual shaft's distance from its port. The port leaves 1.5 mm radial clearance
    #: about an upright shaft, 0.3 mm at the 40 degree tilt limit (8 mm hole, 5 mm shaft, 1 mm
    #: grommet); the stop sits under the 1 mm the shaft may ever be off its axis
    rcm_measured_warn: float = 0.0005
    rcm_measured_stop: float = 0.0008
    #: rad, the largest joint following error (command sent minus actual). At the joints' top
    #: speeds the servo lags about 0.012 rad (base) and 0.024 rad (wrists): beyond these the arm
    #: is blocked (docs/safety.md)
    following_warn: float = 0.03
    following_stop: float = 0.06
    #: N, the external force on a tool (tool–tissue). Warn above what box-trainer novices apply
    #: (4.7 N peak, Horeman et al. 2010); stop motion into the contact at 10 N, under the lowest
    #: tissue-damage thresholds of strong tissue (fascia 11.4 N, Rodrigues et al. 2012); stop the
    #: tools when an impact overshoots the limit by half (docs/safety.md)
    force_warn: float = 5.0
    force_limit: float = 10.0
    force_stop: float = 15.0


@dataclass(frozen=True)
class SimConfig:
    #: s, physics step (250 Hz: two per 125 Hz control period). At a control rate faster than
    #: this (the e-Series' 500 Hz) the backend steps physics at the control period instead.
    #: 4 ms rather than 2 ms halves PegTransfer's physics cost; RCM accuracy (b), grasping and
    #: every expert were re-measured at it (README).
    timestep: float = 0.004
    #: s, time constant of the stiff contacts (jaws, task objects) and the jaw coupling: MuJoCo
    #: needs at least two physics steps (it silently softens anything stiffer), so it is set here
    #: once rather than clamped differently at each timestep
    contact_timeconst: float = 0.008


@dataclass(frozen=True)
class TeleopConfig:
    """Input devices (`roboscope_gym.teleop.devices`): dead zones, gains, hold timing and the
    haptic force limits (m, rad, s, N; stick and SpaceMouse deflections as fractions of full)."""

    #: the loop's watchdog: input older than this stops both tools (s)
    watchdog_s: float = 0.1
    #: terminal keyboard (no key-up events): a key counts as held this long after its first
    #: character, covering the OS auto-repeat delay (GNOME 0.5 s, Windows ~0.5 s; X11's default
    #: 0.66 s needs `xset r rate 500 30` or a larger value here) ...
    terminal_hold_first: float = 0.6  # s
    #: ... and this long after each repeat (repeats come every 0.03-0.04 s at 25-33 Hz)
    terminal_hold_repeat: float = 0.12  # s
    #: Touch stylus, rate control about an anchor (the paper's linear dead zone)
    touch_dead_zone: float = 0.005  # m of stylus travel from the anchor that commands nothing
    touch_rate_gain: float = 50.0  # 1/m: rate per metre beyond the dead zone (full rate 20 mm past it)
    #: Touch stylus roll (the paper's rotational dead zone), relative to the anchor's roll
    touch_roll_dead_zone: float = math.radians(10.0)  # rad
    touch_roll_gain: float = 1.0 / math.radians(45.0)  # 1/rad: full roll rate 45 deg past the dead zone
    touch_roll_sign: float = 1.0  # +1: positive gimbal roll (OpenHaptics gimbal 3) is CW; -1 flips it
    #: a single stylus button counts as grasp / release only after it has been the only button for
    #: this long, so that pressing both (the clutch) does not nudge the jaws on the way
    touch_chord_window: float = 0.08  # s
    #: force feedback: device force = scale * tool contact force, clamped in magnitude
    touch_force_scale: float = 0.5  # N on the stylus per N on the jaws
    #: 3D Systems Touch data sheet: continuous exertable force (24 h) 0.88 N, maximum exertable
    #: force at the nominal position (orthogonal arms) 3.3 N. Rendering is clamped to
    #: `touch_force_limit` (default: the continuous figure) and never above the peak.
    touch_force_limit: float = 0.88  # N
    touch_force_peak: float = 3.3  # N
    #: gamepad sticks (radial dead zone) and analog triggers, fractions of full travel
    gamepad_stick_dead_zone: float = 0.15
    gamepad_trigger_dead_zone: float = 0.05
    #: SpaceMouse cap, per axis, fraction of full deflection
    spacemouse_dead_zone: float = 0.1
    spacemouse_roll_sign: float = 1.0  # +1: positive twist (pyspacemouse `yaw`) is CW; -1 flips it

    def __post_init__(self) -> None:
        if not 0.0 < self.touch_force_limit <= self.touch_force_peak:
            raise ValueError(
                f"touch_force_limit must be in (0, touch_force_peak = {self.touch_force_peak} N], "
                f"got {self.touch_force_limit} N"
            )
        for name in ("gamepad_stick_dead_zone", "gamepad_trigger_dead_zone", "spacemouse_dead_zone"):
            if not 0.0 <= getattr(self, name) < 1.0:
                raise ValueError(f"{name} must be in [0, 1) of full deflection, got {getattr(self, name)}")


def _nonneg(name: str, v) -> float:
    if (isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating) or not math.isfinite(v)
            or v < 0):
        raise ValueError(f"DomainRandomisation.{name} must be a finite number >= 0 (0 turns the knob off), got {v!r}")
    return float(v)


@dataclass(frozen=True)
class DomainRandomisation:
    """Domain randomisation of the simulation (`gym.make(id, randomise=DomainRandomisation(...))`),
    for policies meant to move to the real trainer. Every knob is off (0) by default; with all of
    them off an env is exactly today's (no draw is made). What is drawn is drawn at each reset from
    the env's own random stream (`np_random`, so the same reset seed gives the same draw) and applied
    to MuJoCo's model fields after the nominal values are put back (`model.randomise`); observation
    noise and action latency are the env's. Only in simulation: the ur backend refuses it.

    Ranges are half-widths of uniform draws (``x`` -> U(-x, x)) unless said otherwise; units beside
    each (m, rad, deg, fractions). docs/environments.md lists them with suggested values."""

    #: m, each coordinate of each camera's position (the endoscope and its fisheye source move as one,
    #: so do the stereo pair)
    camera_pos: float = 0.0
    #: rad, each component of a small rotation vector turning each camera about its own centre
    camera_rot: float = 0.0
    #: deg, the pinhole cameras' vertical field of view (`cam_fovy`; the fisheye's lens keeps its 160 deg)
    camera_fovy: float = 0.0
    #: m, each coordinate of each light's position (its direction is kept)
    light_pos: float = 0.0
    #: fraction: each light's diffuse and specular colour, and the headlight's, scaled by U(1-x, 1+x)
    light_intensity: float = 0.0
    #: each geom's red, green and blue (0-1) shifted by U(-x, x), clipped to [0, 1] (alpha kept)
    colour: float = 0.0
    #: fraction: each task object's mass (and inertia, so its shape's mass distribution is kept) scaled
    #: by U(1-x, 1+x)
    mass: float = 0.0
    #: fraction: the sliding, torsional and rolling friction of the task objects', the jaws' and the box
    #: floor's geoms scaled by one U(1-x, 1+x) per episode (MuJoCo takes a contact's larger friction of
    #: its two geoms, so one factor scales every contact among them: `model.randomise`)
    friction: float = 0.0
    #: standard deviation of Gaussian noise added to each `agent_pos` element, in its unit (rad; rad/s
    #: and m/s for the velocities)
    agent_pos_noise: float = 0.0
    #: standard deviation of Gaussian noise added to each `environment_state` element, in its unit
    #: (mostly m; the task's page names each element's)
    state_noise: float = 0.0
    #: (min, max) whole env steps an action waits before it is commanded, drawn per episode
    #: (uniformly, both ends included); the delayed command is what the safety guard judges, and
    #: the first steps of an episode command rest (zeros) until the first action arrives
    action_latency: tuple[int, int] = (0, 0)

    #: the knobs applied to the model at reset (the others are the env's, each step)
    MODEL_KNOBS = ("camera_pos", "camera_rot", "camera_fovy", "light_pos", "light_intensity", "colour", "mass",
                   "friction")

    def __post_init__(self) -> None:
        for name in (*self.MODEL_KNOBS, "agent_pos_noise", "state_noise"):
            _nonneg(name, getattr(self, name))
        for name in ("light_intensity", "mass", "friction"):
            if getattr(self, name) >= 1.0:
                raise ValueError(f"DomainRandomisation.{name} is a fraction below 1 (a scale U(1-x, 1+x) must stay "
                                 f"positive), got {getattr(self, name)!r}")
        if self.camera_fovy >= 30.0:
            raise ValueError(f"DomainRandomisation.camera_fovy must be below 30 deg, got {self.camera_fovy!r}")
        lat = self.action_latency
        if (not isinstance(lat, tuple | list) or len(lat) != 2
                or not all(isinstance(v, int | np.integer) and not isinstance(v, bool) for v in lat)
                or not 0 <= lat[0] <= lat[1] <= 25):
            raise ValueError("DomainRandomisation.action_latency must be a (min, max) pair of whole env steps with "
                             f"0 <= min <= max <= 25 (one second at 25 Hz), got {lat!r}")
        object.__setattr__(self, "action_latency", (int(lat[0]), int(lat[1])))

    @property
    def active(self) -> bool:
        """Whether any knob is on."""
        return any(getattr(self, n) for n in (*self.MODEL_KNOBS, "agent_pos_noise", "state_noise")) or \
            self.action_latency != (0, 0)

    @classmethod
    def suggested(cls) -> DomainRandomisation:
        """The ranges docs/environments.md suggests as a start for sim-to-real (ours: chosen to
        cover a set-up's plausible errors, not measured on the real trainer)."""
        return cls(camera_pos=0.003, camera_rot=0.03, camera_fovy=3.0, light_pos=0.02, light_intensity=0.3,
                   colour=0.1, mass=0.3, friction=0.3, agent_pos_noise=0.001, state_noise=0.0005,
                   action_latency=(0, 2))


@dataclass(frozen=True)
class RoboScopeConfig:
    """Everything the twin and the controllers are built from."""

    tool: ToolConfig = field(default_factory=ToolConfig)
    box: BoxConfig = field(default_factory=BoxConfig)
    mounts: tuple[ArmMount, ArmMount] = ARM_MOUNTS
    command: CommandScale = field(default_factory=CommandScale)
    control: ControlConfig = field(default_factory=ControlConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    servo: ServoConfig = field(default_factory=ServoConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    teleop: TeleopConfig = field(default_factory=TeleopConfig)

    def with_rates(self, control_rate_hz: float | None = None, env_rate_hz: float | None = None) -> RoboScopeConfig:
        """This configuration at other rates (None keeps a rate); checked by `check_rates`."""
        c = self.control
        if control_rate_hz is None and env_rate_hz is None:
            return self
        return replace(self, control=replace(c, rate_hz=c.rate_hz if control_rate_hz is None else control_rate_hz,
                                             env_rate_hz=c.env_rate_hz if env_rate_hz is None else env_rate_hz))

    def mount(self, arm: str) -> ArmMount:
        for m in self.mounts:
            if m.name == arm:
                return m
        raise KeyError(f"unknown arm {arm!r}; choose one of {ARM_NAMES}")


DEFAULT = RoboScopeConfig()
