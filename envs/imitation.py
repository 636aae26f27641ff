"""TaskGraspImitation: the robosuite world of the imitation loop (the paper's Section VI-F, Fig. 13).

A table holds the candidate objects (default: a hammer, a toy sedan and a mug, seeded variations) on their
stands, as a `SceneConfig` lays them out (envs/scene.py). At a side table a floating human hand
(`HumanDemonstrator`, envs/human.py) performs, at every reset, a demonstration grasp drawn from held-out
human grasps for a hidden task; then robosuite's Panda, carrying our SDH-like or Armar-like hand, acts.
`make_imitation_env("sdh", seed=...)` (envs/factory.py) builds it through robosuite's registry.

Arm actions are absolute joint targets (robosuite's JOINT_POSITION controller, absolute input), finger
actions one value in [-1, 1] per independent finger joint (`TaskGraspSkill.finger_command` maps joint targets
onto them). The later controller substeps of each step run fast, bit for bit (envs/substeps.py).
"""

from __future__ import annotations

import copy
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import mujoco
import numpy as np
from robosuite.environments.manipulation.manipulation_env import ManipulationEnv
from robosuite.models.arenas import TableArena
from robosuite.models.tasks import ManipulationTask
from robosuite.utils.observables import Observable, sensor

from taskgrasp_skill.envs.demonstrator import DemoGrasp
from taskgrasp_skill.envs.grasp_world import Contact, Support
from taskgrasp_skill.envs.human import DEMO_OBJECT, HumanDemonstrator
from taskgrasp_skill.envs.objects import ObjectInstance, make_object
from taskgrasp_skill.envs.objects.robosuite_object import TaskGraspObject
from taskgrasp_skill.envs.physics import DEFAULT_PHYSICS, PhysicsSettings
from taskgrasp_skill.envs.scene import HOME_QPOS, TABLE_SIZE, TABLE_TOP, SceneConfig
from taskgrasp_skill.envs.substeps import FastSubsteps, controller_config
from taskgrasp_skill.envs.transforms import invert, matrix_to_pose, pose_to_matrix
from taskgrasp_skill.exceptions import InvalidInputError, check_name
from taskgrasp_skill.features import TASKS
from taskgrasp_skill.hands import ROBOT_HAND_NAMES, get_hand
from taskgrasp_skill.hands.robosuite_gripper import gripper_name
from taskgrasp_skill.skill.config import LIFT_HELD
from taskgrasp_skill.skill.world import Candidate, Demonstration


def check_world(robot_hand: str, task: str | None, scene: SceneConfig) -> None:
    """Check the arguments of an imitation world before anything is built.

    Raises:
        UnknownNameError: an unknown robot hand or task.
        InvalidInputError: a scene that is not a SceneConfig.
    """
    check_name("robot hand", robot_hand, ROBOT_HAND_NAMES)
    if not isinstance(scene, SceneConfig):
        raise InvalidInputError(f"scene must be a SceneConfig; got {type(scene).__name__}")
    if task is not None:
        check_name("task", task, TASKS)


class TaskGraspImitation(FastSubsteps, ManipulationEnv):
    """Table, candidate objects, Panda + robot hand, and a human hand that demonstrates a hidden task.

    Build it with `make_imitation_env`; robosuite.make("TaskGraspImitation", ...) takes the same arguments.

    Args:
        robots: robosuite's robot (the Panda).
        robot_hand: the robot's hand, "sdh" or "armar".
        scene: the table's layout.
        demos: the held-out human grasps to demonstrate (None or empty: no demonstration).
        task: the hidden task (None: drawn at each reset).
        seed: seeds the objects, their yaws and the demonstration drawn.
        physics: contact and solver settings.
        control_freq: env steps per second.
        horizon: robosuite's horizon (the episode is never done by it: ignore_done).
        has_renderer: robosuite's on-screen renderer.
        has_offscreen_renderer: robosuite's offscreen renderer.
        use_camera_obs: camera observations.
        **kwargs: passed on to robosuite's ManipulationEnv.

    Raises:
        UnknownNameError: an unknown robot hand or task.
        InvalidInputError: a scene that is not a SceneConfig, or no demonstration of the task.
    """

    def __init__(self, robots: str = "Panda", robot_hand: str = "sdh", scene: SceneConfig = SceneConfig(),
                 demos: Sequence[DemoGrasp] | None = None, task: str | None = None, seed: int | None = None,
                 physics: PhysicsSettings = DEFAULT_PHYSICS, control_freq: int = 20, horizon: int = 400,
                 has_renderer: bool = False, has_offscreen_renderer: bool = False, use_camera_obs: bool = False,
                 **kwargs: Any):
        check_world(robot_hand, task, scene)
        self.robot_hand = robot_hand
        self.scene = scene
        self.physics = physics
        self.rng = np.random.default_rng(seed)  # robosuite's base class re-creates it from the same seed
        self.demonstrator = HumanDemonstrator(demos or [], task, physics)
        self.demo_observation: Demonstration | None = None
        super().__init__(robots=robots, gripper_types=gripper_name(robot_hand),
                         controller_configs=kwargs.pop("controller_configs", controller_config(robot_hand)),
                         initialization_noise=None, use_camera_obs=use_camera_obs, has_renderer=has_renderer,
                         has_offscreen_renderer=has_offscreen_renderer, control_freq=control_freq, horizon=horizon,
                         ignore_done=True, hard_reset=True, seed=seed, **kwargs)

    # ---- the layout and the demonstration, as attributes -----------------------------------------
    @property
    def slots(self) -> tuple[tuple[float, float], ...]:
        """The candidates' (x, y) places on the table (the scene's)."""
        return self.scene.slots

    @property
    def riser_height(self) -> float:
        """The stands' height (the scene's)."""
        return self.scene.riser_height

    @property
    def upside_down(self) -> tuple[str, ...]:
        """The classes standing on their rim (the scene's)."""
        return self.scene.upside_down

    @property
    def on_side(self) -> tuple[str, ...]:
        """The classes lying on their side (the scene's)."""
        return self.scene.on_side

    @property
    def demo(self) -> DemoGrasp | None:
        """The grasp the human demonstrates at this table (None: no demonstrations given)."""
        return self.demonstrator.demo

    @property
    def demo_instance(self) -> ObjectInstance | None:
        """The demonstration object."""
        return self.demonstrator.instance

    @property
    def demo_frames(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The scene's body poses (xpos, xquat) every 10th physics step of the demonstration."""
        return self.demonstrator.frames

    # ---- model ---------------------------------------------------------------------------------
    def _load_model(self):
        super()._load_model()
        self.robots[0].init_qpos = np.array(HOME_QPOS)
        robot = self.robots[0].robot_model
        robot.set_base_xpos(robot.base_xpos_offset["table"](TABLE_SIZE[0]))
        arena = TableArena(table_full_size=TABLE_SIZE, table_friction=(1.0, 5e-3, 1e-4),
                           table_offset=(0, 0, TABLE_TOP))
        arena.set_origin([0, 0, 0])
        classes = self.scene.objects
        seeds = self.rng.integers(0, 10_000, size=len(classes))
        self.instances = [make_object(c, int(s)) for c, s in zip(classes, seeds)]
        self.yaws = self.rng.uniform(-0.4, 0.4, size=len(self.instances))
        self.objects = [TaskGraspObject(f"{c}{i}", inst, on_rim=c in self.scene.upside_down)
                        for i, (c, inst) in enumerate(zip(classes, self.instances))]
        human = self.demonstrator
        human.draw(self.rng)
        self.offsets = self.scene.offsets(self.rng)  # after every other draw: a staged table draws none
        extra = [TaskGraspObject(DEMO_OBJECT, human.instance)] if human.demo else []
        self.model = ManipulationTask(mujoco_arena=arena, mujoco_robots=[robot],
                                      mujoco_objects=self.objects + extra)
        self._add_stage()

    def _add_stage(self) -> None:
        """The side table, the candidates' risers and the human hand, merged into the task's MJCF."""
        root = ET.Element("mujoco")
        world = ET.SubElement(root, "worldbody")
        self.demonstrator.add_stage(world)
        self.scene.add_risers(world, self.instances, self.yaws, self.offsets)
        self.demonstrator.add_hand(root, world)
        for el in world:
            self.model.worldbody.append(el)
        for tag in ("actuator", "equality"):
            for el in root.findall(tag):
                target = self.model.root.find(tag)
                if target is None:
                    target = ET.SubElement(self.model.root, tag)
                for child in el:
                    target.append(child)

    def _initialize_sim(self, xml_string=None):
        super()._initialize_sim(xml_string)
        m = self.sim.model._model
        # robosuite's base.xml forces its own solver options at every rebuild: put ours back
        ids = [g for g in range(m.ngeom) if m.geom_contype[g] or m.geom_conaffinity[g]]
        self.physics.apply(m, np.array(ids))

    def _setup_references(self):
        super()._setup_references()
        m = self.sim.model._model
        self.object_body_ids = [m.body(o.root_body).id for o in self.objects]
        self.demonstrator.bind(m, self.sim.data._data)
        self.arm_qadr = np.array([m.jnt_qposadr[m.joint(f"robot0_joint{i}").id] for i in range(1, 8)])
        hand = get_hand(self.robot_hand)
        self.robot_finger_qadr = np.array(
            [m.jnt_qposadr[m.joint(f"gripper0_right_{j.name}").id] for j in hand.independent_joints])
        self.robot_geoms = np.array([g for g in range(m.ngeom)
                                     if m.body(m.geom_bodyid[g]).name.startswith(("robot0_", "gripper0_"))
                                     and (m.geom_contype[g] or m.geom_conaffinity[g])])
        self.hand_geoms = np.array([g for g in self.robot_geoms if m.body(m.geom_bodyid[g]).name.startswith("gripper0_")])
        self._robot_set = frozenset(int(g) for g in self.robot_geoms)  # collision queries test membership often
        self._arm_set = self._robot_set.difference(int(g) for g in self.hand_geoms)
        self.palm_site = m.site("gripper0_right_grip_site").id
        # semantic part of every object geom: robosuite prefixes our "<part>_<i>" geom names with the object's
        self.geom_part = {}
        for obj in self.model.mujoco_objects:
            prefix = obj.naming_prefix
            for g in range(m.ngeom):
                name = m.geom(g).name
                if name.startswith(prefix):
                    self.geom_part[g] = name[len(prefix):].rsplit("_", 1)[0]
        self.base_body = m.body("robot0_base").id

    def _setup_observables(self):
        observables = super()._setup_observables()

        @sensor(modality="object")
        def object_poses(obs_cache):
            d = self.sim.data._data
            return np.concatenate([np.r_[d.xpos[b], d.xquat[b]] for b in self.object_body_ids])

        observables["object_poses"] = Observable(name="object_poses", sensor=object_poses,
                                                 sampling_rate=self.control_freq)
        return observables

    # ---- reset: place objects, demonstrate ----------------------------------------------------
    def _reset_internal(self):
        super()._reset_internal()
        d = self.sim.data._data
        for i, (obj, yaw) in enumerate(zip(self.objects, self.yaws)):
            self.sim.data.set_joint_qpos(obj.joints[0], self.scene.rest_qpos(i, obj.instance, yaw, self.offsets[i]))
        if self.demo:
            demo_obj = [o for o in self.model.mujoco_objects if o.name == DEMO_OBJECT][0]
            self.sim.data.set_joint_qpos(demo_obj.joints[0], self.demonstrator.object_qpos())
        mujoco.mj_forward(self.sim.model._model, d)
        self._settle(0.2)
        self.demo_observation = None
        if self.demo:
            self.demo_observation = self._demonstrate()
        # each object's own resting height: a lift is measured from it, whatever the object's size and stand
        self.rest_heights = np.array([d.xpos[b][2] for b in self.object_body_ids])

    def _demonstrate(self) -> Demonstration:
        """The human demonstrates with the robot held still; returns what an observer sees."""
        q_arm = self.sim.data._data.qpos[self.arm_qadr].copy()
        obs = self.demonstrator.perform(lambda: self._hold_arm(q_arm), self.contacts_with)
        self._settle(0.1)
        return obs

    def _hold_arm(self, q: np.ndarray) -> None:
        d = self.sim.data._data
        d.qpos[self.arm_qadr] = q
        d.qvel[[self.sim.model._model.jnt_dofadr[self.sim.model._model.joint(f"robot0_joint{i}").id]
                for i in range(1, 8)]] = 0.0

    def _settle(self, seconds: float) -> None:
        """Step the physics with the arm held still (objects come to rest on the table)."""
        m, d = self.sim.model._model, self.sim.data._data
        q = d.qpos[self.arm_qadr].copy()
        for _ in range(int(seconds / m.opt.timestep)):
            mujoco.mj_step(m, d)
            self._hold_arm(q)

    def set_human_palm(self, world_T_palm: np.ndarray, teleport: bool = False) -> None:
        """Move the human hand's mocap target (and, if `teleport`, the hand itself) to a palm pose.

        Args:
            world_T_palm: the palm's pose (world, 4x4).
            teleport: put the hand there at once, not only its target.
        """
        self.demonstrator.set_palm(world_T_palm, teleport)

    # ---- state queries used by the skill -------------------------------------------------------
    def body_pose(self, body: int) -> np.ndarray:
        """World pose of a body (4x4).

        Args:
            body: the body's id.
        """
        d = self.sim.data._data
        return pose_to_matrix(d.xpos[body], d.xquat[body])

    def human_palm_pose(self) -> np.ndarray:
        """World pose of the human hand's palm frame (4x4)."""
        return self.demonstrator.palm_pose()

    def robot_palm_pose(self) -> np.ndarray:
        """World pose of the robot hand's palm frame (4x4; robosuite's eef site sits on it)."""
        d = self.sim.data._data
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = d.site_xmat[self.palm_site].reshape(3, 3), d.site_xpos[self.palm_site]
        return T

    def robot_base_pose(self) -> np.ndarray:
        """World pose of the arm's base frame (4x4; the frame Pinocchio's arm model works in)."""
        return self.body_pose(self.base_body)

    def contacts_with(self, body: int, geoms: np.ndarray) -> list[Contact]:
        """Contacts between `body` and the given geoms.

        Args:
            body: the body's id.
            geoms: the other side's geom ids.

        Returns:
            The contacts, positions and normals in the body's frame.
        """
        m, d = self.sim.model._model, self.sim.data._data
        obj_T_world = invert(self.body_pose(body))
        geom_set = set(int(g) for g in geoms)
        out, f = [], np.zeros(6)
        for i in range(d.ncon):
            c = d.contact[i]
            g1, g2 = int(c.geom1), int(c.geom2)
            b1, b2 = m.geom_bodyid[g1], m.geom_bodyid[g2]
            if b1 == body and g2 in geom_set:
                obj_g, hand_g, sign = g1, g2, -1.0
            elif b2 == body and g1 in geom_set:
                obj_g, hand_g, sign = g2, g1, 1.0
            else:
                continue
            mujoco.mj_contactForce(m, d, i, f)
            out.append(Contact(self.geom_part.get(obj_g, "unknown"), (obj_T_world @ np.append(c.pos, 1.0))[:3],
                               obj_T_world[:3, :3] @ (sign * c.frame[:3]), float(f[0]), m.geom(hand_g).name))
        return out

    def robot_collides(self, exclude_body: int | None = None) -> bool:
        """Whether the robot touches anything but `exclude_body` right now: the table, an object, or its own arm.

        Arm links touching each other count: with joint 6 near zero and joint 7 turned far, link 7 folds onto
        link 5, and in execution that contact holds the wrist short of its target, so the hand closes
        somewhere the simulated check never saw. (Hand-internal contacts do not count: closing fingers touch
        each other.)

        Args:
            exclude_body: a body the robot may touch (None: none).
        """
        m, d = self.sim.model._model, self.sim.data._data
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        robot, arm = self._robot_set, self._arm_set
        for i in range(d.ncon):
            c = d.contact[i]
            g1, g2 = int(c.geom1), int(c.geom2)
            if c.dist > 0:
                continue
            if g1 in arm and g2 in arm:
                return True
            if (g1 in robot) == (g2 in robot):
                continue
            other = g2 if g1 in robot else g1
            if exclude_body is not None and m.geom_bodyid[other] == exclude_body:
                continue
            return True
        return False

    # ---- the skill's world interface (taskgrasp_skill.skill.SkillWorld) ----------------------------
    @property
    def control_dt(self) -> float:
        """Seconds per env step."""
        return 1.0 / self.control_freq

    def candidates(self) -> list[Candidate]:
        """The objects on the table the robot may pick, with their current poses and supports."""
        return [Candidate(o.name, o.instance, self.body_pose(b), b, self._supports(i, b),
                          self.rest_rotation(o.instance.object_class))
                for i, (o, b) in enumerate(zip(self.objects, self.object_body_ids))]

    def rest_rotation(self, object_class: str) -> np.ndarray | None:
        """How a class rests on its stand (world-aligned from object, yaw aside; a copy): None for upright.

        Args:
            object_class: the object's class.
        """
        return self.scene.rest_rotation(object_class)

    def _supports(self, index: int, body: int) -> tuple:
        """The table top and the object's riser blocks as `Support` boxes in the object's frame (a stand it meets
        with its rim plates flagged so)."""
        m, d = self.sim.model._model, self.sim.data._data
        obj_T_world = invert(self.body_pose(body))
        out = []
        for g in range(m.ngeom):
            name = m.geom(g).name
            if self.scene.stands_under(name, index):
                world_T_geom = np.eye(4)
                world_T_geom[:3, :3] = d.geom_xmat[g].reshape(3, 3)
                world_T_geom[:3, 3] = d.geom_xpos[g]
                pos, quat = matrix_to_pose(obj_T_world @ world_T_geom)
                stand = name.startswith("riser") and self.instances[index].object_class in self.upside_down
                out.append(Support(tuple(pos), tuple(m.geom_size[g]), tuple(quat), stand))
        return tuple(out)

    def arm_q(self) -> np.ndarray:
        """The arm's joint angles (7,)."""
        return self.sim.data._data.qpos[self.arm_qadr].copy()

    def finger_q(self) -> np.ndarray:
        """The robot hand's independent finger joint angles."""
        return self.sim.data._data.qpos[self.robot_finger_qadr].copy()

    def _set_robot_qpos(self, q_arm: np.ndarray, q_fingers: np.ndarray) -> None:
        """Write the arm's and the hand's joint angles (independent finger joints, couplings applied) into qpos."""
        m, d = self.sim.model._model, self.sim.data._data
        hand = get_hand(self.robot_hand)
        full = dict(zip(hand.joint_names, hand.full_q(np.clip(q_fingers, hand.lower, hand.upper))))
        d.qpos[self.arm_qadr] = q_arm
        for j in hand.joint_names:
            d.qpos[m.jnt_qposadr[m.joint(f"gripper0_right_{j}").id]] = full[j]

    def configuration_collides(self, q_arm: np.ndarray, q_fingers: np.ndarray, ignore_body: int = -1) -> bool:
        """Whether the robot at a configuration would touch the table, any object or its own arm.

        Args:
            q_arm: the arm's joint angles.
            q_fingers: the hand's independent finger joint angles.
            ignore_body: a body it may touch (-1: none).
        """
        m, d = self.sim.model._model, self.sim.data._data
        saved = d.qpos.copy()
        self._set_robot_qpos(q_arm, q_fingers)
        try:
            return self.robot_collides(exclude_body=ignore_body if ignore_body >= 0 else None)
        finally:
            d.qpos[:] = saved
            mujoco.mj_forward(m, d)

    def robot_fingertips(self) -> np.ndarray:
        """World positions of the robot hand's fingertip sites (n_fingers, 3), in the hand's fingertip order."""
        m, d = self.sim.model._model, self.sim.data._data
        return np.array([d.site_xpos[m.site(f"gripper0_right_{t.name}").id] for t in get_hand(self.robot_hand).fingertips])

    # ---- rehearsal (taskgrasp_skill.skill.RehearsalWorld) ------------------------------------------
    @contextmanager
    def rehearsal(self) -> Iterator["TaskGraspImitation"]:
        """Inside, the robot may be placed and stepped; on exit the physics state is restored exactly.

        robosuite's controllers cache the robot's state between steps (joint positions, goals, torques), so
        their plain attributes are restored too (with mj_getState / mj_setState for the physics); the step
        counter, clock and observables are left alone. An agent stepping the env afterwards sees the episode
        go on bit for bit as if nothing had run.
        """
        m, d = self.sim.model._model, self.sim.data._data
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        state = np.empty(mujoco.mj_stateSize(m, spec))
        mujoco.mj_getState(m, d, state, spec)
        holders = [h for r in self.robots
                   for h in (r.composite_controller, *r.part_controllers.values(), *r.gripper.values())]
        cached = [{k: copy.deepcopy(v) for k, v in vars(h).items()
                   if v is None or isinstance(v, (np.ndarray, float, int, bool, np.number))} for h in holders]
        try:
            yield self
        finally:
            mujoco.mj_setState(m, d, state, spec)
            mujoco.mj_forward(m, d)
            for h, attrs in zip(holders, cached):
                vars(h).update(attrs)

    def place_robot(self, q_arm: np.ndarray, q_fingers: np.ndarray) -> None:
        """Put the robot at rest at a configuration (inside `rehearsal` only: it teleports the robot).

        Args:
            q_arm: the arm's joint angles.
            q_fingers: the hand's independent finger joint angles.
        """
        m, d = self.sim.model._model, self.sim.data._data
        self._set_robot_qpos(q_arm, q_fingers)
        robot_dofs = [m.jnt_dofadr[j] for j in range(m.njnt)
                      if m.joint(j).name.startswith(("robot0_", "gripper0_"))]
        d.qvel[robot_dofs] = 0.0
        mujoco.mj_forward(m, d)

    def rehearse_step(self, action: np.ndarray) -> None:
        """One control period of the physics under `action`, as `step` runs it, without observations or counters.

        Args:
            action: absolute arm joint targets, then one command per independent finger joint.
        """
        for i in range(int(self.control_timestep / self.model_timestep)):  # robosuite's MujocoEnv.step, physics only
            if self.lite_physics:
                self.sim.step1()
            else:
                self.sim.forward()
            self._pre_action(action, i == 0)
            if self.lite_physics:
                self.sim.step2()
            else:
                self.sim.step()

    def reward(self, action=None) -> float:
        """Sparse: 1 once an object is lifted 5 cm off its stand in the robot's hand."""
        return float(self._check_success())

    def _check_success(self) -> bool:
        """Whether an object in the robot's hand has risen `LIFT_HELD` above where it came to rest at reset."""
        d = self.sim.data._data
        for b, rest in zip(self.object_body_ids, self.rest_heights):
            if d.xpos[b][2] - rest >= LIFT_HELD and self.contacts_with(b, self.hand_geoms):
                return True
        return False
