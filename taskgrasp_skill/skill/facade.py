"""TaskGraspSkill: watch a human grasp, infer the task, pick the object and a grasp for the robot's own hand.

The paper's Section VI-F as a plug-in for any agent:

    t*  = argmax_t p(t | o, a, c, BN^H)        infer_goal()      human networks, one per task
    o*  = argmax_o p(o | t*, BN^R)             select_object()   robot networks, over the table's objects
    a*  = argmax_a p(a | o*, t*, BN^R)         select_grasp()    planner hypotheses, reachable, collision-free
    act()                                      the arm and finger actions that execute a* (Pinocchio IK)

With `decision="bayes"` the choice serves the whole goal distribution instead of t* alone. The skill
talks to its world through `SkillWorld`; a `RehearsalWorld` also lets it try its best grasps with the
robot before committing.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from taskgrasp_skill.exceptions import InvalidInputError, check_name
from taskgrasp_skill.hands import ROBOT_HAND_NAMES, get_hand
from taskgrasp_skill.kinematics import ArmKinematics
from taskgrasp_skill.model_files import HandModels, check_models_dir, default_models_dir
from taskgrasp_skill.skill import goal as goal_inference
from taskgrasp_skill.skill.check import GraspCheck
from taskgrasp_skill.skill.config import SkillConfig
from taskgrasp_skill.skill.executor import PlanExecutor, finger_command, plan_waypoints
from taskgrasp_skill.skill.experience import Experience, learn
from taskgrasp_skill.skill.objects import select_object
from taskgrasp_skill.skill.ranking import rank_grasps
from taskgrasp_skill.skill.policy import GraspPolicy, PolicyInput, resolve_policy
from taskgrasp_skill.skill.rehearsal import Rehearser
from taskgrasp_skill.skill.results import GoalEstimate, GraspChoice, ObjectChoice, Plan
from taskgrasp_skill.skill.scoring import TaskScorer, TaskTarget
from taskgrasp_skill.skill.world import Candidate, Demonstration, SkillWorld


class TaskGraspSkill:
    """The skill: BN^H (human) for the goal, BN^R (robot hand) for object and grasp, IK for the arm.

    Args:
        robot_hand: the robot hand's name ("sdh" or "armar").
        config: the settings (default: the hand's preset, `SkillConfig.for_hand(robot_hand)`).
        models_dir: the trained models (default: those shipped with the package).
        seed: the random stream of hypothesis draws and sensor noise.
        policy: which checked grasp to execute: "bn-rehearse" (the best grasps tried with the robot first),
            "bn" (the check's choice), "random", a `module:callable` name or a `GraspPolicy` (skill/policy.py).

    Raises:
        UnknownNameError: an unknown robot hand.
        CorruptFileError: a network missing or unreadable.
        InvalidInputError: networks that belong to another hand.

    Example:
        >>> skill = TaskGraspSkill("sdh", SkillConfig.for_hand("sdh", rehearse=0))
        >>> skill.config.rehearse
        0
    """

    def __init__(self, robot_hand: str = "sdh", config: SkillConfig | None = None, *,
                 models_dir: str | Path | None = None, seed: int = 0, policy: str | GraspPolicy = "bn-rehearse"):
        check_name("robot hand", robot_hand, ROBOT_HAND_NAMES)
        self.robot_hand, self.hand, self.human = robot_hand, get_hand(robot_hand), get_hand("human")
        self.config = SkillConfig.for_hand(robot_hand) if config is None else config
        if not isinstance(self.config, SkillConfig):
            raise InvalidInputError(f"config must be a SkillConfig; got {type(config).__name__}")
        folder = check_models_dir(models_dir if models_dir is not None else default_models_dir())
        self.human_models = HandModels.load(folder / "human" / self.config.goal_networks, "human")
        self.robot_models = HandModels.load(folder / robot_hand / "full", robot_hand)
        self._check_models()
        self.arm = ArmKinematics(self.hand)
        self.scorer = TaskScorer(self.robot_models, self.config.min_goal_weight)
        self.checker = GraspCheck(self.hand, self.arm, self.scorer, self.config)
        self.rehearser = Rehearser(self.hand, self.arm, self.scorer, self.config)
        self.policy = resolve_policy(policy)
        self.rng = np.random.default_rng(seed)
        self.evidence: dict[str, object] | None = None
        self.plan: Plan | None = None
        self.executor: PlanExecutor | None = None

    def seed(self, seed: int) -> None:
        """Restart the random stream: an episode seeded alike plans alike, whatever ran before it."""
        self.rng = np.random.default_rng(seed)

    def _check_models(self) -> None:
        """Refuse networks trained for another hand (their fcon width gives them away)."""
        for models, spec in ((self.human_models, self.human), (self.robot_models, self.hand)):
            for task, net in models.networks.items():
                var = net.variables_.get("fcon")
                if var is not None and var.dim != spec.dof:
                    raise InvalidInputError(
                        f"the {task} network in the {spec.name} models has fcon of dimension {var.dim}, but the "
                        f"{spec.name} hand has {spec.dof} joints: these models belong to another hand")

    def observe(self, demo: Demonstration, noise: float = 0.0, constraints: bool = True) -> dict[str, object]:
        """The evidence (Fig. 9 features) perceived from a demonstration, kept for `infer_goal`."""
        self.evidence = goal_inference.perceive(demo, self.human, self.rng, noise, constraints)
        return self.evidence

    def infer_goal(self, evidence: Mapping[str, object] | None = None) -> GoalEstimate:
        """p(task | o, a, c) from BN^H, on `evidence` (feature name -> value) or on what was last observed.

        Raises:
            InvalidInputError: no evidence, or evidence that is not a mapping.
            UnknownNameError: a feature name the human hand's features do not have.
        """
        ev = evidence if evidence is not None else self.evidence
        if ev is None:
            raise InvalidInputError("observe a demonstration (or pass evidence) before infer_goal")
        return goal_inference.infer_goal(self.human_models, goal_inference.check_evidence(ev, self.human))

    def learn(self, experience: Experience, weight: float = 1.0) -> tuple[str, ...]:
        """Update the robot networks' parameters from one executed grasp (Dirichlet counts); the tasks updated.

        After an episode: `skill.learn(episode_experience(skill, outcome))` (taskgrasp_skill.loop). The update
        equals training on the same grasps in one go (`taskgrasp train --experience`).

        Raises:
            InvalidInputError: not an `Experience`, a bad weight, or networks saved without their counts.
        """
        return learn(self.robot_models, experience, weight)  # the networks reset their caches themselves

    def task_weights(self, task: TaskTarget) -> dict[str, float]:
        """The tasks a target asks to serve, with their weights."""
        return self.scorer.task_weights(task)

    def acting_target(self, goal: GoalEstimate) -> str | GoalEstimate:
        """What the choice serves: t* alone ('map') or the whole goal distribution ('bayes')."""
        return goal.task if self.config.decision == "map" else goal

    def select_object(self, candidates: list[Candidate], task: TaskTarget) -> ObjectChoice:
        """p(o | t) over the candidates (`Candidate`s, as `world.candidates()` gives them) from BN^R."""
        return select_object(self.scorer, candidates, task, self.config.object_prior)

    def rank_grasps(self, candidate: Candidate, task: TaskTarget) -> list[GraspChoice]:
        """Planner hypotheses on the object, approached and scored by p(a | o, t), best first."""
        cfg = self.config
        return rank_grasps(self.hand, self.scorer, candidate, task, self.rng, cfg.n_hypotheses, cfg.face_points,
                           cfg.plan_workers)

    def select_grasp(self, candidate: Candidate, task: TaskTarget,
                     world: SkillWorld) -> tuple[list[GraspChoice], GraspChoice | None]:
        """Every ranked hypothesis with its checks, and the reachable, stable grasp the choice rule prefers."""
        return self.checker.select(candidate, task, world, self.rng)

    def plan_episode(self, world: SkillWorld, goal: GoalEstimate | None = None) -> Plan:
        """Goal, object, grasp (as the policy chooses among the checked ones) and the motion; kept for `act`."""
        goal = goal or self.infer_goal()
        target = self.acting_target(goal)
        choice = self.select_object(world.candidates(), target)
        ranked, grasp = self.select_grasp(choice.candidate, target, world)
        ranked, grasp = self.policy(self, PolicyInput(goal, target, choice, tuple(ranked), grasp, world))
        waypoints = () if grasp is None else plan_waypoints(self.hand, self.arm, world, choice.candidate, grasp,
                                                            self.config)
        self.plan = Plan(goal, choice, tuple(ranked), grasp, waypoints)
        self.executor = PlanExecutor(self.hand, waypoints)
        return self.plan

    @property
    def done(self) -> bool:
        """Whether every waypoint of the plan has been executed."""
        return self.executor is None or self.executor.done

    @property
    def phase(self) -> str:
        """The phase of the next action ('done' once finished)."""
        return "done" if self.executor is None else self.executor.phase

    def act(self, obs: object = None, world: SkillWorld | None = None) -> np.ndarray:
        """The next action: arm joint targets and finger commands in [-1, 1] (`obs` is not read).

        Raises:
            InvalidInputError: no plan with a motion to execute.
        """
        if self.executor is None or not self.executor.waypoints:
            raise InvalidInputError("no executable plan: call plan_episode first (and check plan.grasp)")
        return self.executor.act(world)

    def finger_command(self, q: np.ndarray) -> np.ndarray:
        """robosuite finger actions in [-1, 1] for finger joint targets."""
        return finger_command(self.hand, q)
