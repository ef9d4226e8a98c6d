"""Stand-ins that honour the real hardware libraries' interfaces (ur_rtde, dynamixel_sdk, pyserial),
with a simulation behind them and faults on demand: the `ur` path runs without a robot."""
