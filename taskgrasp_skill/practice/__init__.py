"""Practice: the robot executes its own grasps on training seeds and keeps what happened (the experience table).

`session` runs practice episodes (`run_practice`, `PracticePolicy`); `experience` is the table they write
(schema, atomic per-episode files, checked reads). `taskgrasp train --experience` learns from it, as
`TaskGraspSkill.learn` does one grasp at a time.
"""

from taskgrasp_skill.practice.experience import experience_targets, load_experience
from taskgrasp_skill.practice.session import DEFAULT_TRIES, PracticePolicy, practice_episode, run_practice

__all__ = ["DEFAULT_TRIES", "PracticePolicy", "experience_targets", "load_experience", "practice_episode",
           "run_practice"]
