"""The simulated robot: a kinematic KUKA LBR iiwa 7 R800 in pybullet (DIRECT mode, no GUI).

pybullet_data ships only the iiwa 14 R820 (``kuka_iiwa/model.urdf``), whose arm is 20 mm
longer in two places. :func:`r800_urdf` corrects it to the R800's data-sheet geometry
(joint axes on the vertical line with all joints at 0):

============================  ======  ==========  =================================
segment                       R820    R800        how
============================  ======  ==========  =================================
floor to joint 2              0.360   **0.340**   joint 1 to 2 shortened 0.2025 -> 0.1825
joint 2 to joint 4            0.420   **0.400**   joint 2 to 3 shortened 0.2045 -> 0.1845
joint 4 to joint 6            0.400   0.400       unchanged (0.1845 + 0.2155)
joint 6 to flange             --      **0.126**   joint 7 at 0.081 + new fixed flange 0.045
============================  ======  ==========  =================================

so the flange sits 0.34 + 0.40 + 0.40 + 0.126 = 1.266 m above the floor with all joints at 0.
The meshes of links 1 and 2 are shrunk along the shortened segment so the picture matches.
Joint limits and speeds are the R800's.

Frames: the robot base frame is pybullet's world frame, origin on the floor at the centre of
the base (no base offset), z up, x pointing forward (the base's connector side is -x). The
flange frame is link 7's frame moved 0.045 m along its z axis to the flange face; with all
joints at 0 it is parallel to the base frame. ``Pose.position``/``rpy`` are this flange frame
in the base frame: the flange points down with joint 7 near 0 at rpy (pi, 0, pi), the same
rotation as (0, pi, 0); rpy (pi, 0, 0) also points down but needs joint 7 near its 175 deg limit.

It is a kinematic simulation: joints are set with ``resetJointState`` to the setpoints of the
same planned trajectory the KUKA client streams (:mod:`~pipeline.runtime.robots.trajectory`,
slowed by the same speed scale); nothing is stepped, so there is no gravity, dynamics or
collision checking.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from matplotlib.image import imsave

from pipeline.fileio import write_atomic
from pipeline.runtime.robots.base import Pose, RobotError, RobotState
from pipeline.runtime.robots.trajectory import MAX_SPEED, Follower, JointPath


@contextlib.contextmanager
def _quiet_stderr():
    """pybullet's C code prints its build time to fd 2 on import; keep the CLI's output clean."""
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


with _quiet_stderr():
    import pybullet as p
    import pybullet_data

LIMITS = np.radians([170, 120, 170, 120, 170, 120, 175])  # R800 joint limits, +/- (rad)
REST = np.radians([0, 30, 0, -60, 0, 60, 0])  # the start pose, and the IK seed and rest pose
# Joint 6 axis to the flange face, as the brief gives it for the Medien-Flansch elektrisch.
# KUKA's data sheet gives the same 0.126 m for the bare A7 output flange; a media flange
# mounted on it would add its own height, so check this figure against the real cell.
FLANGE_M = 0.126
POSITION_TOL_M = 0.005
ORIENTATION_TOL = math.radians(3)
IK_ROUNDS = 20

_JOINT_XYZ = {"lbr_iiwa_joint_2": "0 0 0.1825", "lbr_iiwa_joint_3": "0 0.1845 0"}
_MESH_SCALE = {"lbr_iiwa_link_1": "1 1 0.9012", "lbr_iiwa_link_2": "1 0.9022 1"}  # new / old length
_FLANGE_IN_LINK7 = FLANGE_M - 0.081  # link 7's frame is 0.081 m past joint 6 in the R820 URDF


def r800_urdf() -> str:
    """pybullet_data's iiwa 14 URDF corrected to the iiwa 7 R800, with a fixed flange link."""
    data = Path(pybullet_data.getDataPath()) / "kuka_iiwa"
    robot = ET.fromstring((data / "model.urdf").read_text())
    for i, joint in enumerate(robot.iter("joint")):
        name = joint.get("name")
        if name in _JOINT_XYZ:
            joint.find("origin").set("xyz", _JOINT_XYZ[name])
        limit = joint.find("limit")
        limit.set("lower", repr(-LIMITS[i]))
        limit.set("upper", repr(LIMITS[i]))
        limit.set("velocity", repr(MAX_SPEED[i]))
    for link in robot.iter("link"):
        for mesh in link.iter("mesh"):
            mesh.set("filename", str(data / mesh.get("filename")))
            if link.get("name") in _MESH_SCALE:
                mesh.set("scale", _MESH_SCALE[link.get("name")])
    flange = ET.SubElement(robot, "joint", name="lbr_iiwa_joint_flange", type="fixed")
    ET.SubElement(flange, "parent", link="lbr_iiwa_link_7")
    ET.SubElement(flange, "child", link="lbr_iiwa_link_flange")
    ET.SubElement(flange, "origin", xyz=f"0 0 {_FLANGE_IN_LINK7:.4f}", rpy="0 0 0")
    inertial = ET.SubElement(ET.SubElement(robot, "link", name="lbr_iiwa_link_flange"), "inertial")
    ET.SubElement(inertial, "mass", value="0.01")
    ET.SubElement(inertial, "inertia", ixx="1e-6", ixy="0", ixz="0", iyy="1e-6", iyz="0", izz="1e-6")
    return ET.tostring(robot, encoding="unicode")


def _angle_between(q1: tuple[float, ...], q2: tuple[float, ...]) -> float:
    """Rotation angle (rad) between two unit quaternions."""
    return 2 * math.acos(min(1.0, abs(float(np.dot(q1, q2)))))


class SimRobot:
    """The R800 in its own pybullet client, following planned joint paths on the runtime clock.

    A motion's clock starts at the first ``update`` after ``move_to``; each update advances the
    path by the time since the last one (slowed to ``speed_limit``), and it ends exactly on target.
    """

    def __init__(self, rel_vel: float = 0.2, name: str = "sim") -> None:
        if not 0 < rel_vel <= 1:
            raise RobotError(f"robot {name!r}: rel_vel must be in (0, 1], got {rel_vel}")
        self.name = name
        self.rel_vel = rel_vel
        self._client: int | None = None
        self._body = -1
        self._flange = -1
        self._q = REST.copy()
        self._flange_pose: tuple[tuple[float, ...], tuple[float, ...]] | None = None
        self.speed_limit = math.inf  # m/s at the arm's fastest point, set by the speed-and-separation monitor
        self._motion: Follower | None = None
        self._last_update: float | None = None
        self._status = "idle"
        self._pose: str | None = None
        self._error: str | None = None
        self._hand_guiding = False

    def connect(self) -> None:
        """Start a DIRECT physics client and load the floor and the R800 at the current joints."""
        if self._client is not None:
            return
        client = p.connect(p.DIRECT)
        if client < 0:
            raise RobotError(f"robot {self.name!r}: pybullet could not start a physics client")
        try:
            p.loadURDF(str(Path(pybullet_data.getDataPath()) / "plane.urdf"), physicsClientId=client)
            with tempfile.TemporaryDirectory(prefix="hri-iiwa7-") as tmp:
                urdf = Path(tmp) / "iiwa7_r800.urdf"
                urdf.write_text(r800_urdf())
                self._body = p.loadURDF(str(urdf), useFixedBase=True, physicsClientId=client)
        except p.error as e:
            p.disconnect(client)
            raise RobotError(f"robot {self.name!r}: pybullet could not load the R800 model: {e}") from None
        self._client = client
        self._flange = p.getNumJoints(self._body, physicsClientId=client) - 1
        self._apply(self._q)

    def move_to(self, pose: Pose) -> None:
        """Start a PTP to ``pose`` (IK of its flange pose, else its joints); RobotError if unreachable.

        A taught Cartesian pose wins over its joints: the simulation checks that the pose is
        reachable from the R800's geometry, the real robot moves to the joints taught on it."""
        self._require_connected()
        try:
            target = self._solve(pose) if pose.position is not None else self._check_joints(pose)
        except RobotError as e:
            self._motion, self._status, self._pose, self._error = None, "failed", pose.name, str(e)
            raise
        self._motion, self._last_update = Follower(JointPath.plan(self._q, target, self.rel_vel)), None
        self._status, self._pose, self._error = "moving", pose.name, None

    def hand_guiding(self, on: bool) -> None:
        """Record the mode; the simulation has no hand to guide it."""
        self._hand_guiding = on

    def stop(self) -> None:
        """Freeze the joints where the last update left them; a motion under way becomes idle."""
        if self._motion is not None:
            self._motion, self._status = None, "idle"

    def update(self, now_s: float) -> None:
        """Set the joints to the path's setpoint ``now_s`` minus the last update later (scaled)."""
        m = self._motion
        if m is None or self._client is None:
            return
        dt = 0.0 if self._last_update is None else now_s - self._last_update
        self._last_update = now_s
        self._apply(m.advance(dt, self.speed_limit))
        if m.done:
            self._motion, self._status = None, "arrived"

    def state(self) -> RobotState:
        """Joints (rad) and, when connected, the flange pose in ``extra`` (position m, rpy rad)."""
        extra = {}
        if self._flange_pose is not None:
            extra = {"flange_position": self._flange_pose[0], "flange_rpy": self._flange_pose[1]}
        return RobotState(
            connected=self._client is not None,
            motion=self._status,
            pose=self._pose,
            hand_guiding=self._hand_guiding,
            joints=tuple(float(q) for q in self._q),
            error=self._error,
            extra=extra,
        )

    def disconnect(self) -> None:
        """Close the physics client; the joints stay as they were for the next connect."""
        self._motion = None
        if self._status == "moving":
            self._status = "idle"
        if self._client is not None:
            with contextlib.suppress(p.error):
                p.disconnect(self._client)
        self._client, self._flange_pose = None, None

    def forward(self, joints: tuple[float, ...] | np.ndarray) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """Flange (position m, rpy rad) in the base frame for ``joints`` (rad); the robot stays put."""
        self._require_connected()
        position, quaternion = self._fk(np.asarray(joints, dtype=float))
        self._set(self._q)
        return position, tuple(p.getEulerFromQuaternion(quaternion))

    def snapshot(self, path: str | Path, width: int = 640, height: int = 480) -> Path:
        """Render the robot as it stands (TinyRenderer, CPU) to a PNG at ``path``."""
        self._require_connected()
        view = p.computeViewMatrixFromYawPitchRoll(
            cameraTargetPosition=(0.25, 0.0, 0.5), distance=1.7, yaw=50, pitch=-15, roll=0, upAxisIndex=2
        )
        projection = p.computeProjectionMatrixFOV(fov=45, aspect=width / height, nearVal=0.1, farVal=10)
        image = p.getCameraImage(
            width, height, view, projection, shadow=0, lightDirection=(1, 1, 2),
            renderer=p.ER_TINY_RENDERER, physicsClientId=self._client,
        )[2]
        rgb = np.reshape(np.asarray(image, dtype=np.uint8), (height, width, 4))[:, :, :3]
        return write_atomic(path, lambda tmp: imsave(tmp, rgb, format="png"))

    def _require_connected(self) -> None:
        if self._client is None:
            raise RobotError(f"robot {self.name!r} is not connected")

    def _set(self, q: np.ndarray) -> None:
        for i, angle in enumerate(q):
            p.resetJointState(self._body, i, float(angle), physicsClientId=self._client)

    def _fk(self, q: np.ndarray) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """Set ``q`` and return the flange's link-frame position and quaternion (x, y, z, w)."""
        self._set(q)
        link = p.getLinkState(self._body, self._flange, computeForwardKinematics=True, physicsClientId=self._client)
        return tuple(link[4]), tuple(link[5])

    def _apply(self, q: np.ndarray) -> None:
        """Make ``q`` the robot's joints, in pybullet and in the state."""
        self._q = np.array(q, dtype=float)
        position, quaternion = self._fk(self._q)
        self._flange_pose = position, tuple(p.getEulerFromQuaternion(quaternion))

    def _check_joints(self, pose: Pose) -> np.ndarray:
        q = np.array(pose.joints, dtype=float)
        outside = np.flatnonzero(np.abs(q) > LIMITS + 1e-9)  # a limit itself is allowed
        if outside.size:
            i = int(outside[0])
            raise RobotError(
                f"pose {pose.name!r}: joint {i + 1} at {math.degrees(q[i]):.1f} deg is outside "
                f"the R800's +/-{math.degrees(LIMITS[i]):.0f} deg"
            )
        return q

    def _solve(self, pose: Pose) -> np.ndarray:
        """IK of the flange pose, checked by FK; RobotError naming the pose if it stays off.

        The first round is pybullet's null-space IK from the rest pose, which keeps the arm
        bent like the rest pose and away from the joint limits but stops a few millimetres
        short (the pull to the rest pose fights the target); later rounds refine that with
        plain damped least squares. Every round's angles are wrapped and clipped into the
        limits before FK judges them, so the accepted joints are within limits and verified.
        """
        goal = np.asarray(pose.position, dtype=float)
        orientation = {} if pose.rpy is None else {"targetOrientation": p.getQuaternionFromEuler(pose.rpy)}
        null_space = {
            "lowerLimits": (-LIMITS).tolist(), "upperLimits": LIMITS.tolist(),
            "jointRanges": (2 * LIMITS).tolist(), "restPoses": REST.tolist(),
        }
        self._set(REST)
        try:
            for round_ in range(IK_ROUNDS):  # each round starts from the joints the last one set
                q = np.array(p.calculateInverseKinematics(
                    self._body, self._flange, goal.tolist(), **orientation, **(null_space if round_ == 0 else {}),
                    maxNumIterations=100, residualThreshold=1e-6, physicsClientId=self._client,
                ))
                q = np.clip((q + np.pi) % (2 * np.pi) - np.pi, -LIMITS, LIMITS)
                position, quaternion = self._fk(q)
                position_error = float(np.linalg.norm(np.subtract(position, goal)))
                angle_error = _angle_between(quaternion, orientation["targetOrientation"]) if orientation else 0.0
                if position_error < 1e-4 and angle_error < 1e-3:
                    break
        finally:
            self._set(self._q)
        if not (position_error < POSITION_TOL_M and angle_error < ORIENTATION_TOL):
            raise RobotError(
                f"pose {pose.name!r} is unreachable: IK stays {position_error * 1000:.0f} mm "
                f"and {math.degrees(angle_error):.1f} deg off"
            )
        return q
