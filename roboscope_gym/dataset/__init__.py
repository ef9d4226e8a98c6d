"""The recorded dataset's format: LeRobot v3 datasets written durably (`writer.DemoWriter`: the
features, the per-episode metadata, the checks before anything is written), what a save or a kill
leaves and how `recover` repairs it (`durability`), and the video decoder (`video`). Below the
recording session (`roboscope_gym.recording`), which it knows nothing of."""
