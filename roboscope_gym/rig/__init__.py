"""The real trainer's rig: one file (TOML) that says where everything is and how it is wired (the
arms' IPs, their bases, the tools' TCPs, the ports' pivots, the payloads, the jaw servos, the
control rate), validated on load (`load_rig`), updated in place by the set-up procedures
(`roboscope rig ...`), and turned into the configuration the controllers and the twin run on
(`Rig.config`)."""

from roboscope_gym.rig.file import ArmRig, Rig, RigError, RobotSettings, StandInFault, StandInSettings, load_rig

__all__ = ["ArmRig", "Rig", "RigError", "RobotSettings", "StandInFault", "StandInSettings", "load_rig"]
