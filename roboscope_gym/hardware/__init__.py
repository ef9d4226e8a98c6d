"""Drivers of the real trainer's hardware (the jaw servos; the arms' backend comes beside them).

Nothing is imported here: each driver module loads its own library (dynamixel_sdk, pyserial,
ur_rtde) only when it is used, so the simulation never needs them.
"""
