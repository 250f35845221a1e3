"""An arm's MuJoCo state with named accessors in the task's words, and the one
place where an action becomes motion in each actuator mode."""

from __future__ import annotations

import copy
import warnings

import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.mujoco import wrapper
from dm_control.rl import control

from arm_mj.models import FINGER_SITE, TARGET_BODY, ArmModel


class DivergenceWarning(RuntimeWarning):
    """The simulation became unstable; MuJoCo reset the state and the episode ends."""


class ArmPhysics(dm_mujoco.Physics):
    """dm_control Physics for a planar arm.

    Built with `ArmPhysics.from_arm`. Hot-path accessors read the raw MjData
    arrays through index arrays resolved once from names, so no string lookup
    happens inside a step.
    """

    @classmethod
    def from_arm(cls, arm: ArmModel, control_dt: float = 0.1, physics_dt: float | None = None) -> "ArmPhysics":
        if control_dt <= 0:
            raise ValueError(f"control_dt must be positive, got {control_dt}")
        model = copy.copy(arm.model)  # timestep is set per physics, not on the shared ArmModel
        if arm.mode == "kinematic":
            # No dynamics: one "physics step" is the whole control step.
            model.opt.timestep = control_dt
        elif physics_dt is not None:
            if physics_dt <= 0 or physics_dt > control_dt:
                raise ValueError(f"physics_dt must be in (0, control_dt={control_dt}], got {physics_dt}")
            model.opt.timestep = physics_dt
        physics = cls.from_model(wrapper.MjModel(model))
        physics._configure(arm, control_dt)
        return physics

    def _configure(self, arm: ArmModel, control_dt: float) -> None:
        self.arm = arm
        self.mode = arm.mode
        self.control_dt = control_dt
        m = self.model.ptr
        self._m = m
        self._d = self.data.ptr
        joint_ids = [m.joint(name).id for name in arm.joint_names]
        self._qpos_adr = np.array([m.jnt_qposadr[j] for j in joint_ids])
        self._dof_adr = np.array([m.jnt_dofadr[j] for j in joint_ids])
        self._anchor_ids = np.array(joint_ids[1:], dtype=int)  # joints after the base one
        self._base_joint = joint_ids[0]
        self._finger = m.site(FINGER_SITE).id
        self._mocap = m.body_mocapid[m.body(TARGET_BODY).id]
        self._low = arm.joint_ranges[:, 0].copy()
        self._high = arm.joint_ranges[:, 1].copy()
        self._unlimited = np.isinf(self._high)
        self._n = arm.n_joints
        self._command = np.zeros(self._n)
        self._points = np.empty((self._n, 2))
        self.diverged = False
        mujoco.mj_kinematics(m, self._d)
        self.base = self._d.xanchor[self._base_joint, :2].copy()

    # --- named state, in the task's words -------------------------------------------------

    def joint_angles(self) -> np.ndarray:
        return self._d.qpos[self._qpos_adr]

    def joint_velocities(self) -> np.ndarray:
        return self._d.qvel[self._dof_adr]

    def joint_points(self) -> np.ndarray:
        """(n, 2): the points after the base (elbow, ..., finger), relative to the base."""
        points = self._points
        points[:-1] = self._d.xanchor[self._anchor_ids, :2]
        points[-1] = self._d.site_xpos[self._finger, :2]
        points -= self.base
        return points.copy()

    def finger(self) -> np.ndarray:
        return self._d.site_xpos[self._finger, :2] - self.base

    def target(self) -> np.ndarray:
        return self._d.mocap_pos[self._mocap, :2] - self.base

    def set_target(self, xy) -> None:
        self._d.mocap_pos[self._mocap, :2] = np.asarray(xy, dtype=float) + self.base

    def set_joint_angles(self, angles) -> None:
        """Place the arm (and, for servos, their set-points) at `angles`, at rest."""
        angles = np.asarray(angles, dtype=float)
        self._d.qpos[self._qpos_adr] = angles
        self._d.qvel[self._dof_adr] = 0.0
        if self.mode == "position":
            self._d.ctrl[:] = angles

    # --- actuation ------------------------------------------------------------------------

    def set_action(self, action: np.ndarray) -> None:
        """Apply a normalised action in [-1, 1]^n (already validated and clipped).

        kinematic: joint rates (rad/s), angle += action * dt at the next step, as the seeds.
        position:  the same rates integrated into the servos' set-points.
        torque:    normalised motor torques, scaled by each motor's gear.
        """
        if self.mode == "kinematic":
            self._command[:] = action
        elif self.mode == "position":
            setpoint = self._d.ctrl + action * self.control_dt
            np.clip(setpoint, self._low, self._high, out=setpoint)
            self._d.ctrl[:] = setpoint
        else:
            self._d.ctrl[:] = action

    def step(self, nstep: int = 1) -> None:
        if self.mode == "kinematic":
            self._step_kinematic(nstep)
            return
        try:
            super().step(nstep)
        except control.PhysicsError as err:
            # MuJoCo has already reset the state to qpos0, so observations stay finite.
            self.diverged = True
            warnings.warn(f"simulation diverged, the episode ends: {err}", DivergenceWarning, stacklevel=2)

    def _step_kinematic(self, nstep: int) -> None:
        d = self._d
        dt = self.control_dt * nstep
        previous = d.qpos[self._qpos_adr]
        qpos = np.clip(previous + self._command * dt, self._low, self._high)
        d.qvel[self._dof_adr] = (qpos - previous) / dt
        if self._unlimited.any():
            # An unlimited joint wraps, as the seeds' angles do (r %= 2 pi), so it never grows without bound.
            qpos[self._unlimited] = np.mod(qpos[self._unlimited] + np.pi, 2 * np.pi) - np.pi
        d.qpos[self._qpos_adr] = qpos
        d.time += dt
        mujoco.mj_kinematics(self._m, d)
