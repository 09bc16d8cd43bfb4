"""One PyBullet world: a design on a terrain, stepped at the control rate with joint-velocity actions.

Each ``Simulator`` owns its own PyBullet client (DIRECT by default), so many can live in one process or across
worker processes. States follow ``modbot.sim.layout``.
"""

from __future__ import annotations

import hashlib
import math
from functools import cache
from pathlib import Path

import numpy as np

from modbot import files, paths
from modbot.bullet import pybullet
from modbot.design.catalog import CATALOG, available_torque, motor_command
from modbot.design.design import Design
from modbot.design.urdf import actuated_joint_names, urdf_string
from modbot.sim.config import SimConfig
from modbot.sim.layout import DesignLayout
from modbot.sim.pybullet_terrain import build_terrain
from modbot.terrain import Terrain, sample_heightmap

pb = pybullet()


class SimulationBuildError(ValueError):
    """A design or terrain that PyBullet cannot turn into a world; the message names it."""


@cache
def _urdf_text(ports: str) -> str:
    return urdf_string(Design.from_string(ports))


def urdf_path(design: Design) -> Path:
    """The design's URDF on disk, for PyBullet, which loads files only.

    The file lives in this user's private cache folder under a name holding the sha256 of the contents this code
    generates, so another code version or catalog gets its own file. A file found there is used only if its bytes
    are exactly the ones expected (checked at every load, which costs microseconds next to loading it): anything
    else there -- a planted or stale file, a half-written one -- is replaced, never trusted."""
    text = _urdf_text(design.to_string())
    digest = hashlib.sha256(text.encode()).hexdigest()[:32]
    try:
        path = paths.cache_dir("urdf") / f"{design.to_string()}-{digest}.urdf"
        try:
            if path.read_text(encoding="utf-8") == text:
                return path
        except (OSError, UnicodeDecodeError):
            pass
        files.write_text(path, text)
    except OSError as err:
        raise SimulationBuildError(f"design {design.to_string()}: cannot store its URDF for the simulator ({err})"
                                   ) from None
    return path


class Simulator:
    def __init__(self, design: Design, terrain: Terrain, config: SimConfig | None = None, gui: bool = False):
        self.design = design
        self.terrain = terrain
        self.config = config or SimConfig()
        self.layout = DesignLayout.of(design)
        self.client = pb.connect(pb.GUI if gui else pb.DIRECT)
        self._build_world()
        c = self.client
        index = {pb.getJointInfo(self.robot, j, physicsClientId=c)[1].decode(): j
                 for j in range(pb.getNumJoints(self.robot, physicsClientId=c))}
        self.joint_names = actuated_joint_names(design)
        self.joints = [index[n] for n in self.joint_names]
        self.drive_joints = [j for j, n in zip(self.joints, self.joint_names) if n.endswith("_drive")]  # port order
        specs = [j for node in design.modules for j in CATALOG.module(node.type).joints]
        self.max_speed = np.array([j.max_speed for j in specs])
        self.max_torque = np.array([j.torque_limit for j in specs])  # stall (peak) torques
        self._no_load_speed = np.array([j.actuator.max_speed for j in specs])
        self._motor_lists = (self.max_torque.tolist(), self._no_load_speed.tolist())  # for motor_command
        self.lower = np.array([j.lower for j in specs])
        self.upper = np.array([j.upper for j in specs])
        self.standing = np.array([a for node in design.modules
                                  for a in CATALOG.standing_angles(node.type, node.port)])
        self._limited = np.isfinite(self.lower)
        self._module_gather = self._module_state_gather()
        self._joints_now = None  # joint readings taken at the end of the last step, while still current
        self._set_contact_properties()
        # The world as built, before any step: every reset goes back to it (see ``reset``).
        self._fresh_world = pb.saveState(physicsClientId=self.client)
        self._stepped = False  # whether the world has been stepped since it was built or restored
        self.torques = np.zeros(len(self.joints))
        self.steps = 0

    # --- construction -----------------------------------------------------------------------------------------
    def _build_world(self) -> None:
        """Gravity, engine settings, terrain and robot in an empty world, always in this order, so that a rebuilt
        world has the same body ids and is the same world bit for bit."""
        c = self.client
        pb.setGravity(0, 0, -9.81, physicsClientId=c)
        pb.setPhysicsEngineParameter(fixedTimeStep=self.config.physics_dt,
                                     numSolverIterations=self.config.solver_iterations, physicsClientId=c)
        try:
            self.terrain_ids = build_terrain(c, self.terrain, friction=CATALOG.ground_friction)
        except pb.error as err:
            self.close()
            raise SimulationBuildError(f"terrain {self.terrain.key}: the simulator cannot build it ({err})") from None
        path = urdf_path(self.design)
        try:
            self.robot = pb.loadURDF(str(path), basePosition=(0, 0, 1), physicsClientId=c)
        except pb.error as err:
            self.close()
            raise SimulationBuildError(f"design {self.design.to_string()}: the simulator cannot load its URDF "
                                       f"{path} ({err})") from None

    def _module_state_gather(self) -> np.ndarray:
        """Indices into [angles..., velocities...] that give the module states in layout order."""
        n = len(self.joints)
        out, k = [], 0
        for node in self.design.modules:
            m = len(CATALOG.module(node.type).joints)
            angles = range(k, k + (m if node.type == "leg" else 1))  # a wheel's drive angle is not kept
            out += [*angles, *range(n + k, n + k + m)]
            k += m
        return np.array(out, dtype=int)

    def _set_contact_properties(self) -> None:
        c, r = self.client, self.robot
        pb.changeDynamics(r, -1, lateralFriction=CATALOG.body.friction, physicsClientId=c)
        for name, j in zip(self.joint_names, self.joints):
            if name.endswith("_knee"):
                pb.changeDynamics(r, j, lateralFriction=CATALOG.leg.foot_friction, physicsClientId=c)
            elif name.endswith("_drive"):
                pb.changeDynamics(r, j, lateralFriction=CATALOG.wheel.friction,
                                  anisotropicFriction=CATALOG.wheel.anisotropic_friction, physicsClientId=c)
        # Disable PyBullet's default velocity motors everywhere; our own motor commands replace them each step.
        pb.setJointMotorControlArray(r, self.joints, pb.VELOCITY_CONTROL, targetVelocities=[0] * len(self.joints),
                                     forces=list(self.max_torque), physicsClientId=c)

    # --- episode control --------------------------------------------------------------------------------------
    def reset(self, seed: int | None = None, perturb: bool = True) -> np.ndarray:
        """Place the robot near the start with (seeded) perturbations, let it settle, and return the state.

        A world that has been stepped is first restored to the state saved when it was built: Bullet keeps contact
        pairs and their order from earlier steps, and teleporting the robot back does not clear them, so an episode
        in a reused world would depend on the episodes before it (which worker process ran which jobs).
        ``restoreState`` puts back the saved contact state too, so an episode comes out bit for bit as in a new
        world (tested), at a fraction of the cost of rebuilding it (resetSimulation and loading the URDF and the
        terrain again, ~30 ms)."""
        if self._stepped:
            pb.restoreState(self._fresh_world, physicsClientId=self.client)
        self._stepped = True
        rng = np.random.default_rng(seed)
        cfg = self.config
        c, r = self.client, self.robot
        amount = 1.0 if perturb else 0.0

        def u(scale: float, n: int | None = None):
            return amount * rng.uniform(-scale, scale, n)

        q0 = self.standing + u(cfg.perturb_joints, len(self.joints))
        q0 = np.where(self._limited, np.clip(q0, self.lower, self.upper), q0)
        x, y, yaw = float(u(cfg.perturb_xy)), float(u(cfg.perturb_xy)), float(u(cfg.perturb_yaw))
        for j, q in zip(self.joints, q0):
            pb.resetJointState(r, j, float(q), 0.0, physicsClientId=c)
        quat = pb.getQuaternionFromEuler((0, 0, yaw))
        pb.resetBasePositionAndOrientation(r, (x, y, 1.0), quat, physicsClientId=c)
        pb.resetBaseVelocity(r, (0, 0, 0), (0, 0, 0), physicsClientId=c)
        lowest = self._lowest_point_below_base()
        gx, gy = np.meshgrid(np.linspace(-0.5, 0.5, 11), np.linspace(-0.5, 0.5, 11))
        ground = float(self.terrain.height_at(x + gx, y + gy).max())
        pb.resetBasePositionAndOrientation(r, (x, y, ground + lowest + cfg.spawn_clearance), quat, physicsClientId=c)
        self._joints_now = None
        self._hold(q0, cfg.settle_time)
        self.steps = 0
        self.torques[:] = 0
        return self.state()

    def _lowest_point_below_base(self) -> float:
        """Distance from the base origin down to the lowest point of the robot, in its current pose."""
        c, r = self.client, self.robot
        base_z = pb.getBasePositionAndOrientation(r, physicsClientId=c)[0][2]
        lows = [pb.getAABB(r, j, physicsClientId=c)[0][2] for j in [-1, *range(pb.getNumJoints(r, physicsClientId=c))]]
        return base_z - min(lows)

    def _hold(self, q: np.ndarray, duration: float) -> None:
        """Stand still: position-hold the joints at ``q`` (drive wheels braked) for ``duration`` seconds."""
        c, r = self.client, self.robot
        targets = np.where(self._limited, q, 0.0)
        for _ in range(int(round(duration / self.config.physics_dt))):
            readings = pb.getJointStates(r, self.joints, physicsClientId=c)
            current = np.array([s[0] for s in readings])
            velocity = np.clip(np.where(self._limited, 5.0 * (targets - current), 0.0), -self.max_speed,
                               self.max_speed)
            self._command_motors([s[1] for s in readings], velocity.tolist())
            pb.stepSimulation(physicsClientId=c)

    def available_torque(self, speed: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Each actuator's torque bound at the joint speeds ``speed`` when driving towards ``target`` (the
        catalog's torque–speed line: peak at stall, zero at the no-load speed, peak when braking)."""
        return available_torque(self.max_torque, self._no_load_speed, speed, target)

    def _command_motors(self, speed: list[float], target: list[float]) -> None:
        """Velocity motors for one physics sub-step, on the torque–speed line (``catalog.motor_command``); joint
        speeds and velocity targets as lists of floats, rad/s."""
        step_target, force = motor_command(*self._motor_lists, speed, target)
        pb.setJointMotorControlArray(self.robot, self.joints, pb.VELOCITY_CONTROL, targetVelocities=step_target,
                                     forces=force, physicsClientId=self.client)

    def step(self, action: np.ndarray) -> np.ndarray:
        """Apply joint-velocity targets (fractions of max speed) for one control period; return the new state."""
        c, r = self.client, self.robot
        action = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
        if action.shape != (len(self.joints),):
            raise ValueError(f"action: expected shape ({len(self.joints)},) for design {self.design}, "
                             f"got {action.shape}")
        velocity = action * self.max_speed
        readings = self._joints_now or pb.getJointStates(r, self.joints, physicsClientId=c)
        angles = np.array([s[0] for s in readings])
        # PyBullet does not enforce velocity or position limits for velocity motors: never command past a limit
        # within this control period.
        dt = self.config.control_dt
        velocity = np.where(self._limited,
                            np.clip(velocity, (self.lower - angles) / dt, (self.upper - angles) / dt), velocity)
        self._stepped = True
        # The torque bound follows the joint speed through the control period, as the motor's back-EMF does:
        # each sub-step sets it from the speeds the last one left.
        speed = [s[1] for s in readings]
        target = velocity.tolist()
        for k in range(self.config.substeps):
            if k:
                speed = [s[1] for s in pb.getJointStates(r, self.joints, physicsClientId=c)]
            self._command_motors(speed, target)
            pb.stepSimulation(physicsClientId=c)
        # The motors' torques at the end of the period, as legged_gym records them, and the new state's joint
        # angles and velocities.
        readings = pb.getJointStates(r, self.joints, physicsClientId=c)
        self.torques = np.array([s[3] for s in readings])
        self._joints_now = readings
        self.steps += 1
        return self.state()

    # --- readings ---------------------------------------------------------------------------------------------
    def state(self) -> np.ndarray:
        c, r = self.client, self.robot
        pos, quat = pb.getBasePositionAndOrientation(r, physicsClientId=c)
        lin, (wx, wy, wz) = pb.getBaseVelocity(r, physicsClientId=c)
        m = pb.getMatrixFromQuaternion(quat)  # row-major world-from-body rotation
        ang_body = (m[0] * wx + m[3] * wy + m[6] * wz, m[1] * wx + m[4] * wy + m[7] * wz,
                    m[2] * wx + m[5] * wy + m[8] * wz)
        readings = self._joints_now or pb.getJointStates(r, self.joints, physicsClientId=c)
        joints = np.array([s[0] for s in readings] + [s[1] for s in readings])
        body = np.array(pos + pb.getEulerFromQuaternion(quat) + lin + ang_body)
        return np.concatenate([body, joints[self._module_gather]])

    def heightmap(self, state: np.ndarray | None = None) -> np.ndarray:
        """The 21×21 local terrain heights (relative to the body) at the given or current body pose."""
        s = self.state() if state is None else state
        return sample_heightmap(self.terrain.grid, s[0], s[1], s[5], s[2])

    def flipped(self, state: np.ndarray | None = None) -> bool:
        s = self.state() if state is None else state
        roll, pitch = s[3], s[4]
        return math.cos(roll) * math.cos(pitch) < self.config.flip_up_z

    def link_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """World poses of the base and every link's URDF frame: positions (L+1, 3), quaternions wxyz (L+1, 4)."""
        c, r = self.client, self.robot
        pos, quat = pb.getBasePositionAndOrientation(r, physicsClientId=c)
        # The base pose is its centre of mass; shift back to the URDF body frame.
        inertial = pb.getDynamicsInfo(r, -1, physicsClientId=c)[3]
        inv_pos, inv_quat = pb.invertTransform(inertial, (0, 0, 0, 1))
        base_pos, base_quat = pb.multiplyTransforms(pos, quat, inv_pos, inv_quat)
        states = pb.getLinkStates(r, list(range(pb.getNumJoints(r, physicsClientId=c))),
                                  computeForwardKinematics=1, physicsClientId=c)
        positions = np.array([base_pos] + [s[4] for s in states])
        xyzw = np.array([base_quat] + [s[5] for s in states])
        return positions, xyzw[:, [3, 0, 1, 2]]

    def tyre_velocities(self) -> np.ndarray:
        """World velocity (W, 3), m/s, of each wheel's tyre at its lowest point, wheels in port order.

        The point one tyre radius below the wheel's centre: it is still on the ground while the body rolls and
        pitches a little, and its horizontal speed is the tyre's slip (0 when the wheel rolls)."""
        c, r = self.client, self.robot
        down = np.array([0.0, 0.0, -CATALOG.wheel.radius])
        drives = self.drive_joints
        links = pb.getLinkStates(r, drives, computeLinkVelocity=1, physicsClientId=c) if drives else []
        return np.array([np.array(s[6]) + np.cross(s[7], down) for s in links]).reshape(-1, 3)

    def close(self) -> None:
        if self.client is not None and pb.isConnected(self.client):
            pb.disconnect(self.client)
        self.client = None

    def __enter__(self) -> Simulator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
