"""Simulation settings: one typed place for the physics step, perturbations and sensor noise."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from modbot.sim.layout import CONTROL_DT


class SimConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    control_dt: float = Field(CONTROL_DT, gt=0, description="control period, s (the paper's 12 Hz)")
    # 1/60 s × 5, the paper's step, decided by measurement (docs/simulation.md): against 1/120 s × 10 the baseline
    # table's mean is the same (3.31 m over its 30 cells, 2 cm cells within 3.2 %, no flips), contacts on 10 cm
    # stairs and curbs are as steady (no flips, body jitter within 10 %), a seed-paired learning sweep cannot tell
    # the two apart, and a control step costs about half; feet sink deeper (p95 5 mm at 10 cm edges against 2 mm,
    # the foot's radius is 20 mm).
    substeps: int = Field(5, ge=1, description="physics steps per control step: 5 gives the paper's 1/60 s step "
                                               "(see docs/simulation.md for the measurements against 1/120 s)")
    solver_iterations: int = Field(50, ge=1, description="PyBullet constraint solver iterations: enough for the joint "
                                                         "limits and contacts to hold")
    spawn_clearance: float = Field(0.03, ge=0,
                                   description="gap between the lowest foot/wheel and the terrain at spawn, m: no "
                                               "start inside the ground")
    settle_time: float = Field(0.5, ge=0, description="time the robot stands still after spawn before step 0, s: every "
                                                      "episode starts from rest")
    perturb_xy: float = Field(0.05, ge=0, description="uniform start position noise (±), m: the paper's perturbed "
                                                      "starts, so episodes differ")
    perturb_yaw: float = Field(0.1, ge=0, description="uniform start heading noise (±), rad: the paper's perturbed "
                                                      "starts")
    perturb_joints: float = Field(0.1, ge=0, description="uniform joint angle noise around nominal (±), rad: the "
                                                         "paper's perturbed starts")
    flip_up_z: float = Field(0.3, description="flipped when the body's up axis has a world z component below this: "
                                              "ends a lost episode")

    @property
    def physics_dt(self) -> float:
        return self.control_dt / self.substeps


class NoiseConfig(BaseModel):
    """Gaussian sensor noise (standard deviations) of the observation function; zeros turn it off."""

    model_config = ConfigDict(extra="forbid")

    orientation: float = Field(0.01, ge=0, description="roll/pitch noise, rad: the hardware's IMU is not exact, so the "
                                                       "policy must not rely on it")
    angular_velocity: float = Field(0.05, ge=0, description="IMU gyro noise, rad/s (as orientation)")
    joint_angle: float = Field(0.005, ge=0, description="encoder noise, rad (as orientation)")
    joint_velocity: float = Field(0.05, ge=0, description="joint velocity noise, rad/s (as orientation)")
    heightmap: float = Field(0.01, ge=0, description="terrain height noise, m: a real height map is measured, not "
                                                     "given")

    @classmethod
    def off(cls) -> NoiseConfig:
        return cls(orientation=0, angular_velocity=0, joint_angle=0, joint_velocity=0, heightmap=0)
