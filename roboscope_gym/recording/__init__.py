"""Recording sessions: teleoperation and expert sessions into LeRobot datasets (`session`, with its
settings in `settings` and the cameras rendered in their own thread by `render_thread`), and replay
of recorded episodes through the same command path (`replay`). The dataset format itself is
`roboscope_gym.dataset`."""
