"""The closed imitation loop: demonstrate, infer the goal, choose object and grasp, execute, judge.

One concept per module: `episode` (`run_episode`, `execute_plan`), `judge` (the tutor's verdicts on the
executed and the simulated grasps), `outcome` (`EpisodeOutcome`, `summarize`) and `observer`
(`EpisodeObserver`, the hooks through which a recorder such as `taskgrasp_skill.record.RerunObserver`
watches an episode).

Example:
    >>> from taskgrasp_skill.loop import run_episode, summarize
    >>> outcomes = [run_episode(env, skill, ep) for ep in range(10)]  # doctest: +SKIP
    >>> summarize(outcomes)["task_success"]  # doctest: +SKIP
"""

from taskgrasp_skill.loop.episode import LIFT_SUCCESS, MAX_STEPS, episode_experience, execute_plan, run_episode
from taskgrasp_skill.loop.judge import affording_grasps, affording_simulated, chosen_affording, judge_grasp
from taskgrasp_skill.loop.observer import EpisodeObserver
from taskgrasp_skill.loop.outcome import EpisodeOutcome, rate_interval, summarize

__all__ = ["EpisodeOutcome", "EpisodeObserver", "run_episode", "execute_plan", "episode_experience", "summarize",
           "rate_interval", "judge_grasp", "affording_simulated", "affording_grasps", "chosen_affording", "LIFT_SUCCESS",
           "MAX_STEPS"]
