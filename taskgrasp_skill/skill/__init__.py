"""The skill: infer the goal of a human grasp, choose an object and a grasp for the robot's own hand, act.

One concept per module: `goal` (perceive a demonstration, infer p(task | e)), `objects` (p(o | t)),
`ranking` (hypotheses scored by p(a | o, t)), `check` (reach, IK, simulated close), `rehearsal` (try
with the robot, undo, choose), `executor` (waypoints and actions), `experience` (learning from executed
grasps), `config` (`SkillConfig`), `world` (the interface a world implements), `results` (what the skill
decides) and `facade` (`TaskGraspSkill`).
"""

from taskgrasp_skill.skill.config import (DECISIONS, HAND_PRESETS, LIFT_HELD, OBJECT_PRIORS, REHEARSE_POOLS,
                                          SkillConfig)
from taskgrasp_skill.skill.executor import PlanExecutor, finger_command, plan_waypoints
from taskgrasp_skill.skill.experience import Experience
from taskgrasp_skill.skill.facade import TaskGraspSkill
from taskgrasp_skill.skill.ordering import selection_order
from taskgrasp_skill.skill.policy import POLICIES, GraspPolicy, PolicyInput, PolicySkill, resolve_policy
from taskgrasp_skill.skill.rehearsal import observe_grasp
from taskgrasp_skill.skill.results import (GoalEstimate, GraspChoice, ObjectChoice, ObservedGrasp, Plan, Reach,
                                           Rehearsal, SimulatedGrasp, Waypoint)
from taskgrasp_skill.skill.scoring import TaskScorer, TaskTarget, affords, usable
from taskgrasp_skill.skill.world import Candidate, Demonstration, RehearsalWorld, SkillWorld

__all__ = ["TaskGraspSkill", "Experience", "SkillConfig", "HAND_PRESETS", "DECISIONS", "OBJECT_PRIORS",
           "REHEARSE_POOLS", "LIFT_HELD", "Candidate", "Demonstration", "SkillWorld", "RehearsalWorld", "GoalEstimate", "ObjectChoice",
           "GraspChoice", "Reach", "SimulatedGrasp", "ObservedGrasp", "Rehearsal", "Waypoint", "Plan", "PlanExecutor",
           "plan_waypoints", "finger_command", "selection_order", "observe_grasp", "TaskScorer", "TaskTarget",
           "affords", "usable", "GraspPolicy", "PolicyInput", "PolicySkill", "POLICIES", "resolve_policy"]
