"""Baseline: SAC + hindsight experience replay on the goal-conditioned reach
(``RoboScope/TargetTouchGoal-v1``): bring the left tool's tip within 3 mm of a random point.

The env exposes only the tool the task uses (``tools="task"``: a 5-number action, the left arm's
joints) with joint and tip velocities in the state (``velocities=True``); the reward is the task's
own sparse one (-1 until within 3 mm), relabelled by HER; observations are normalised by their
running statistics (saved with the weights). Goal: at least 90 % success
over 50 seeded evaluation episodes within an hour of a 2-core CPU.

    uv run python policies/sac_her_target_reach.py            # the full run, into outputs/sac_her_target_reach
    uv run python policies/sac_her_target_reach.py --steps 300 --eval-episodes 2 --out outputs/tiny
"""

from roboscope_gym.policies.sb3 import Baseline, main

BASELINE = Baseline(
    name="sac_her_target_reach",
    env_id="RoboScope/TargetTouchGoal-v1",
    env_kwargs={"tools": "task", "velocities": True},
    algo="sac",
    her=True,
    steps=60_000,
    net_arch=(256, 256),
    normalize=True,
    algo_kwargs={"learning_starts": 1000, "batch_size": 256, "gamma": 0.95, "tau": 0.05, "learning_rate": 1e-3},
    eval_every=5_000,
    curve_episodes=20,
    eval_episodes=50,
    goal="goal: >= 90 % of 50 seeded episodes within 3 mm",
)

if __name__ == "__main__":
    main(BASELINE)
