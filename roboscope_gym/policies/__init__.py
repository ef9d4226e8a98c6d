"""Policies on the shared command: evaluation (`evaluate`), the stable-baselines3 baselines
(`sb3`) and the learned assistance (`assist`). The scripted experts live with their tasks
(`roboscope_gym.tasks.<name>.expert`, `roboscope_gym.tasks.make_expert`)."""
