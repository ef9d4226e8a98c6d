"""The real trainer's hardware: the UR3s' stand-in, the jaw servos, their errors."""
