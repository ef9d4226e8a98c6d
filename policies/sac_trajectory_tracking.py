"""Baseline: SAC on the paper's trajectory test (``RoboScope/TrajectoryTracking-v1``): the left
tool's tip follows a target moving along the truncated cone or pyramid (shape and centre drawn per
episode) at 15 mm/s.

The tool is fixed to the left one (``task_kwargs={"arm": 0}``) and the env exposes only it
(``tools="task"``: a 5-number action), with joint and tip velocities in the state; the reward is the
task's dense default (``distance`` + ``precision``, docs/tasks.md); observations are normalised by
their running statistics (saved with the weights). Goal: path RMSE under the task's
success threshold (1.5 mm) in at least 50 % of 50 seeded evaluation episodes, within an hour of a
2-core CPU. Ctrl-C stops training early and still saves and evaluates the policy.

    uv run python policies/sac_trajectory_tracking.py          # the full run, into outputs/sac_trajectory_tracking
    uv run python policies/sac_trajectory_tracking.py --steps 300 --eval-episodes 1 --out outputs/tiny
"""

from roboscope_gym.policies.sb3 import Baseline, main

BASELINE = Baseline(
    name="sac_trajectory_tracking",
    env_id="RoboScope/TrajectoryTracking-v1",
    env_kwargs={"tools": "task", "velocities": True, "task_kwargs": {"arm": 0}},
    algo="sac",
    steps=150_000,
    net_arch=(256, 256),
    normalize=True,
    algo_kwargs={"learning_starts": 5000, "batch_size": 256, "gamma": 0.98, "tau": 0.01, "learning_rate": 3e-4,
                 "buffer_size": 300_000},
    eval_every=15_000,
    curve_episodes=5,
    eval_episodes=50,
    goal="goal: path RMSE < 1.5 mm in >= 50 % of 50 seeded episodes",
)

if __name__ == "__main__":
    main(BASELINE)
