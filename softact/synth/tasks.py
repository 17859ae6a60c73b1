"""Task definitions of the virtual demos: object, grasp frame, finger paths and timeline.

Frames: the object frame has its origin at the object's centre of mass and its symmetry axis on
+z; the world has z up with a table at z = 0. A grasp is given by the hand (wrist) frame
expressed in the object frame, see :mod:`softact.synth.skeleton` for the hand axes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from softact.errors import InputError
from softact.synth.objects import RigidObject, make_object


@dataclass(frozen=True, eq=False)
class TaskSpec:
    """Everything :func:`softact.synth.virtual_demo.make_demo` needs to script one demo."""

    name: str
    """Task name, also the demo's ``task`` key."""
    obj: RigidObject
    """The manipulated object."""
    hand_axes: np.ndarray
    """``(3, 3)`` hand x, y, z axes (columns) in the object frame."""
    grasp_point: np.ndarray
    """``(3,)`` point of the object frame origin expressed in the hand frame at the grasp, m."""
    angles_open: np.ndarray
    """``(5, 4)`` pre-shape angles (rad) during the approach."""
    angles_closed: np.ndarray
    """``(5, 4)`` fully closed angles (rad); each closing finger stops where it touches."""
    closing_fingers: tuple[int, ...]
    """Fingers closed onto the object (others keep ``angles_idle``)."""
    angles_idle: np.ndarray | None = None
    """``(5, 4)`` pose of the fingers not in ``closing_fingers``; ``angles_closed`` if None."""
    min_normal_force: float = 0.5
    """Squeeze (grip) force per contact on the hold, N."""
    friction: float = 0.8
    """Coulomb friction coefficient of the pyramid."""
    lift_height: float = 0.10
    """How far the object is lifted, m."""
    approach_offset: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.07]))
    """Start of the approach relative to the grasp, in the hand frame, m (+z = away from the palm)."""
    twist_angle: float = 0.0
    """Rotation of object and hand about the object axis while the object is held by a socket, rad."""
    twist_torque: float = 0.0
    """Resisting torque of the socket during the twist, N·m."""
    reorient_angle: float = 0.0
    """Rotation of the object about the world x axis after the lift (in-hand reorientation), rad."""
    penetration: float = 0.0015
    """Finger closing stops at this depth, m."""
    sequential_closing: tuple[int, ...] = ()
    """Fingers closed joint by joint, proximal first (wrapping), instead of all joints together."""
    palm_gap: float | None = None
    """If set, the grasp point's hand-frame z is chosen so the palm's closest approach to the
    object is this signed distance (m; negative = palm pressed in); else ``grasp_point[2]`` is used."""

    @property
    def hand_rotation(self) -> np.ndarray:
        """Hand-to-object rotation at the grasp."""
        return self.hand_axes

    @property
    def hand_position(self) -> np.ndarray:
        """Wrist position in the object frame at the grasp, m."""
        return -self.hand_axes @ self.grasp_point


def _axes(x: tuple[float, float, float], z: tuple[float, float, float]) -> np.ndarray:
    xa = np.asarray(x, float) / np.linalg.norm(x)
    za = np.asarray(z, float)
    za = za - (za @ xa) * xa
    za /= np.linalg.norm(za)
    return np.stack([xa, np.cross(za, xa), za], axis=1)


def _rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _deg(a: list[list[float]]) -> np.ndarray:
    return np.deg2rad(np.asarray(a, dtype=np.float64))


def task_spec(name: str) -> TaskSpec:
    """The scripted task called ``name`` (see :data:`TASKS`).

    Raises:
        InputError: Unknown task name.
    """
    if name == "power_grasp_cylinder":
        obj = make_object("cylinder", radius=0.03, height=0.15, mass=0.3)
        # Hand x (toward the little finger) points down the cylinder axis, palm faces +y_obj; the
        # hand is turned 20° about its palm normal so the axis runs obliquely across the palm
        # (hypothenar to the index base), as in a natural power grasp.
        axes = _axes((0.0, 0.0, -1.0), (0.0, -1.0, 0.0)) @ _rot_z(np.deg2rad(20.0))
        return TaskSpec(
            name=name, obj=obj, hand_axes=axes,
            grasp_point=np.array([-0.012, 0.055, 0.0]), palm_gap=-0.0008,
            angles_open=_deg([[0, -30, 0, 0], [0, 5, 5, 5], [0, 5, 5, 5], [0, 5, 5, 5], [0, 5, 5, 5]]),
            angles_closed=_deg([[0, 80, 60, 70], [0, 110, 100, 70], [0, 110, 100, 70], [0, 110, 100, 70], [0, 110, 100, 70]]),
            closing_fingers=(0, 1, 2, 3, 4), min_normal_force=0.15, sequential_closing=(1, 2, 3, 4),
        )
    if name == "tripod_pinch_sphere":
        obj = make_object("sphere", radius=0.02, mass=0.05)
        axes = _axes((1.0, 0.0, 0.0), (0.0, 0.0, 1.0))
        return TaskSpec(
            name=name, obj=obj, hand_axes=axes,
            grasp_point=np.array([-0.030, 0.100, -0.070]),
            angles_open=_deg([[0, 0, 0, 0], [0, 10, 10, 10], [0, 10, 10, 10], [0, 30, 40, 30], [0, 30, 40, 30]]),
            angles_closed=_deg([[0, 60, 40, 40], [0, 80, 70, 40], [0, 80, 70, 40], [0, 60, 80, 60], [0, 60, 80, 60]]),
            closing_fingers=(0, 1, 2), min_normal_force=0.3,
            angles_idle=_deg([[0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0], [0, 50, 70, 50], [0, 50, 70, 50]]),
        )
    if name == "bulb_twist":
        obj = make_object("bulb", globe_radius=0.03, base_radius=0.013, base_height=0.025, mass=0.04)
        axes = _axes((1.0, 0.0, 0.0), (0.0, 0.0, 1.0))
        return TaskSpec(
            name=name, obj=obj, hand_axes=axes,
            grasp_point=np.array([-0.035, 0.095, -0.080]),
            angles_open=_deg([[0, 0, 0, 0], [0, 10, 10, 10], [0, 10, 10, 10], [0, 30, 40, 30], [0, 30, 40, 30]]),
            angles_closed=_deg([[0, 60, 40, 40], [0, 80, 70, 40], [0, 80, 70, 40], [0, 60, 80, 60], [0, 60, 80, 60]]),
            angles_idle=_deg([[0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0], [0, 50, 70, 50], [0, 50, 70, 50]]),
            closing_fingers=(0, 1, 2), min_normal_force=0.3, twist_angle=np.deg2rad(90.0), twist_torque=0.02,
            lift_height=0.06,
        )
    if name == "box_reorient":
        obj = make_object("box", size=0.06, mass=0.15)
        axes = _axes((1.0, 0.0, 0.0), (0.0, 0.0, 1.0))
        return TaskSpec(
            name=name, obj=obj, hand_axes=axes,
            grasp_point=np.array([-0.020, 0.105, -0.075]),
            angles_open=_deg([[0, 0, 0, 0], [0, 10, 10, 10], [0, 10, 10, 10], [0, 10, 10, 10], [0, 30, 40, 30]]),
            angles_closed=_deg([[0, 60, 40, 40], [0, 80, 70, 40], [0, 80, 70, 40], [0, 80, 70, 40], [0, 60, 80, 60]]),
            angles_idle=_deg([[0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0], [0, 50, 70, 50]]),
            closing_fingers=(0, 1, 2, 3), min_normal_force=0.3, reorient_angle=np.deg2rad(60.0),
        )
    raise InputError(f"unknown task {name!r}: expected one of {', '.join(TASKS)}")


TASKS = ("power_grasp_cylinder", "tripod_pinch_sphere", "bulb_twist", "box_reorient")
"""Names accepted by :func:`task_spec`."""
