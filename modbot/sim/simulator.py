"""One PyBullet world: a design on a terrain, stepped at the control rate with joint-velocity actions.

Each ``Simulator`` owns its own PyBullet client (DIRECT by default), so many can live in one process or across
worker processes. States follow ``modbot.sim.layout``.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np
import pybullet as pb

from modbot.design.catalog import CATALOG
from modbot.design.design import Design
from modbot.design.urdf import actuated_joint_names, write_urdf
from modbot.sim.config import SimConfig
from modbot.sim.layout import DesignLayout
from modbot.sim.pybullet_terrain import build_terrain
from modbot.terrain import Terrain, sample_heightmap

_URDF_CACHE = Path(tempfile.gettempdir()) / "modbot-urdf"


def urdf_path(design: Design) -> Path:
    """The design's URDF on disk (PyBullet loads files only); written once per process and design."""
    path = _URDF_CACHE / f"{design.to_string()}.urdf"
    if not path.exists():
        tmp = path.with_suffix(f".{id(path)}.tmp")
        write_urdf(design, tmp)
        tmp.replace(path)  # atomic, so parallel workers never read a half-written file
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
        self.max_torque = np.array([j.torque_limit for j in specs])
        self.lower = np.array([j.lower for j in specs])
        self.upper = np.array([j.upper for j in specs])
        self.standing = np.array([a for node in design.modules
                                  for a in CATALOG.standing_angles(node.type, node.port)])
        self._limited = np.isfinite(self.lower)
        self._module_gather = self._module_state_gather()
        self._joints_now = None  # joint readings taken at the end of the last step, while still current
        self._set_contact_properties()
        self._stepped = False  # whether the world has been stepped since it was built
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
        self.terrain_ids = build_terrain(c, self.terrain, friction=CATALOG.ground_friction)
        self.robot = pb.loadURDF(str(urdf_path(self.design)), basePosition=(0, 0, 1), physicsClientId=c)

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

        A world that has been stepped is built anew first: Bullet keeps contact pairs and their order from earlier
        steps, and teleporting the robot back does not clear them, so an episode in a reused world would depend on
        the episodes before it (which worker process ran which jobs). Rebuilding costs ~30 ms."""
        if self._stepped:
            pb.resetSimulation(physicsClientId=self.client)
            self._build_world()
            self._set_contact_properties()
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
            current = np.array([s[0] for s in pb.getJointStates(r, self.joints, physicsClientId=c)])
            velocity = np.where(self._limited, 5.0 * (targets - current), 0.0)
            pb.setJointMotorControlArray(r, self.joints, pb.VELOCITY_CONTROL,
                                         targetVelocities=list(np.clip(velocity, -self.max_speed, self.max_speed)),
                                         forces=list(self.max_torque), physicsClientId=c)
            pb.stepSimulation(physicsClientId=c)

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
        pb.setJointMotorControlArray(r, self.joints, pb.VELOCITY_CONTROL, targetVelocities=list(velocity),
                                     forces=list(self.max_torque), physicsClientId=c)
        self._stepped = True
        for _ in range(self.config.substeps):
            pb.stepSimulation(physicsClientId=c)
        # Joint readings once per control step (reading every sub-step cost ~5 % of the step): the motors' torques
        # at the end of the period, as legged_gym records them, and the new state's joint angles and velocities.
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
