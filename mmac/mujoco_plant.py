"""MuJoCo as the plant: the same URDF, integrated by MuJoCo (docs/mujoco.md).

``simulate(..., method="sampled", plant="mujoco")`` drives it through the
controller's ``update()`` at dt, exactly as the Pinocchio sampled loop does: the
torque is held over [t_k, t_{k+1}) while MuJoCo integrates ``substeps`` steps of
dt / substeps with its RK4 integrator.

Rigid-body settings, so that the two engines integrate the same ODE (2.3):

- the URDF is read without ``<visual>`` and ``<collision>`` (no meshes are needed, and
  no geometry means no contacts; contacts are disabled as well), static bodies are
  fused into their parents as Pinocchio merges them, locked joints become fixed;
- joint limits are disabled, and damping, friction loss, armature and stiffness are
  zero unless friction is asked for;
- every moving body's mass, centre of mass and inertia are set from the Pinocchio plant
  (and set again at each plant event), then ``mj_setConst``;
- gravity is the Pinocchio model's.

Friction (:class:`~mmac.plant.Friction`): the viscous part is MuJoCo's joint damping,
the smooth Coulomb part F_c tanh(q̇/ε) is added to the passive force at every
evaluation (a passive-force callback, set only while a step runs), so both act inside
each RK4 stage as in the Pinocchio loop.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from .errors import ConfigurationError, MmacError
from .robot import Robot

__all__ = ["MujocoPlant", "load_mujoco", "mujoco_model"]


def load_mujoco():
    """The ``mujoco`` module, or a clear error saying how to install it."""
    try:
        import mujoco
    except ImportError as exc:
        raise MmacError('plant="mujoco" needs MuJoCo: pip install "mmac[mujoco]" (or pip install mujoco)') from exc
    return mujoco


def mujoco_model(robot: Robot):
    """An ``MjModel`` of ``robot``'s URDF with the rigid-body settings of the module doc."""
    mujoco = load_mujoco()
    if robot.urdf_path is None:
        raise ConfigurationError(f"plant=\"mujoco\" needs the URDF the robot was loaded from; {robot.name!r} was built in memory")
    try:
        root = ET.parse(robot.urdf_path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise ConfigurationError(f"plant=\"mujoco\": cannot read the URDF {robot.urdf_path}: {exc}") from exc
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for e in link.findall(tag):
                link.remove(e)
    for joint in root.iter("joint"):
        if joint.get("name") in robot.locked_joints:  # held at neutral (0), as Pinocchio's reduced model
            joint.set("type", "fixed")
    if not root.get("name"):  # a nameless <robot>: mmac named it after the file
        root.set("name", robot.name)
    for e in root.findall("mujoco"):
        root.remove(e)
    ext = ET.SubElement(root, "mujoco")
    ET.SubElement(ext, "compiler", fusestatic="true", discardvisual="true", inertiafromgeom="false", balanceinertia="false")
    try:
        model = mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))
    except ValueError as exc:
        raise ConfigurationError(f"MuJoCo could not load the URDF {robot.urdf_path}: {exc}") from exc
    return model


class MujocoPlant:
    """The sampled loop's plant in MuJoCo (same interface as the Pinocchio one:
    :meth:`set_plant`, :meth:`acceleration`, :meth:`step`)."""

    def __init__(self, robot: Robot, *, dt: float, substeps: int = 1, friction=None):
        mujoco = self.mujoco = load_mujoco()
        m = self.model = mujoco_model(robot)
        if m.nv != robot.nv:
            raise ConfigurationError(f"MuJoCo's model of {robot.name!r} has {m.nv} degrees of freedom, Pinocchio's {robot.nv}")
        names = [m.joint(i).name for i in range(m.njnt)]
        missing = [j for j in robot.joint_names if j not in names]
        if missing:
            raise ConfigurationError(f"MuJoCo's model of {robot.name!r} has no joint {missing[0]!r} (it has {names})")
        ids = [names.index(j) for j in robot.joint_names]
        self.qidx = np.array([m.jnt_qposadr[i] for i in ids])
        self.vidx = np.array([m.jnt_dofadr[i] for i in ids])
        self.bodies = [int(m.jnt_bodyid[i]) for i in ids]
        m.opt.timestep = dt / substeps
        m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
        m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT) | int(mujoco.mjtDisableBit.mjDSBL_LIMIT)
        m.opt.gravity[:] = np.asarray(robot.model.gravity.linear, dtype=float)
        m.dof_damping[:] = 0.0
        m.dof_frictionloss[:] = 0.0
        m.dof_armature[:] = 0.0
        m.jnt_stiffness[:] = 0.0
        self.coulomb = None
        if friction is not None:
            Fv, Fc, eps = friction.vectors(robot.nv)
            m.dof_damping[self.vidx] = Fv
            if Fc.any():
                self.coulomb = (Fc, eps)
        self.substeps = int(substeps)
        self.data = mujoco.MjData(m)
        self.set_plant(robot)

    def set_plant(self, robot: Robot) -> None:
        """Every moving body's inertial parameters from the Pinocchio plant ``robot``."""
        mujoco, m = self.mujoco, self.model
        for j, b in enumerate(self.bodies, start=1):
            inertia = robot.model.inertias[j]
            w, V = np.linalg.eigh(np.asarray(inertia.inertia, dtype=float))
            if np.linalg.det(V) < 0:
                V[:, 0] = -V[:, 0]
            quat = np.empty(4)
            mujoco.mju_mat2Quat(quat, np.ascontiguousarray(V).reshape(9))
            m.body_mass[b] = float(inertia.mass)
            m.body_ipos[b] = np.asarray(inertia.lever, dtype=float)
            m.body_iquat[b] = quat
            m.body_inertia[b] = np.maximum(w, 0.0)
        mujoco.mj_setConst(m, self.data)

    def _load(self, q, dq, u):
        d = self.data
        d.qpos[self.qidx] = q
        d.qvel[self.vidx] = dq
        d.qfrc_applied[self.vidx] = u

    def _passive(self, m, d):
        Fc, eps = self.coulomb
        d.qfrc_passive[self.vidx] -= Fc * np.tanh(d.qvel[self.vidx] / eps)

    def _run(self, fn, *args):
        if self.coulomb is None:
            return fn(*args)
        previous = self.mujoco.get_mjcb_passive()  # (a callback of the user's is put back)
        self.mujoco.set_mjcb_passive(self._passive)
        try:
            return fn(*args)
        finally:
            self.mujoco.set_mjcb_passive(previous)

    def acceleration(self, q, dq, u) -> np.ndarray:
        """q̈ at (q, q̇) under the torque u (friction included)."""
        self._load(q, dq, u)
        self._run(self.mujoco.mj_forward, self.model, self.data)
        return self.data.qacc[self.vidx].copy()

    def step(self, q, dq, u):
        """(q, q̇) after dt with u held: ``substeps`` MuJoCo RK4 steps."""
        self._load(q, dq, u)

        def steps():
            for _ in range(self.substeps):
                self.mujoco.mj_step(self.model, self.data)

        self._run(steps)
        return self.data.qpos[self.qidx].copy(), self.data.qvel[self.vidx].copy()
