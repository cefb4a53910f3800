"""A hand as Rerun draws it: the URDF's geometry from Rerun's own loader, placed in the world, and its joints as
one Transform3D row per revolute joint per pose.

Our URDFs have collision geometry only (boxes, cylinders, spheres), which the loader draws as primitives attached
to the link frames; joints move those frames. Everything a pose update needs (frame names, joint origins, the
quaternion algebra) is built once here, so that an update is a few numpy operations and, batched, one Rerun call.
"""

from __future__ import annotations

import numpy as np
import rerun as rr
import rerun.urdf as rru
from rerun.chunk import Chunk

from shared.apps.viewer import columns, paths
from shared.apps.viewer.blueprint import Bounds
from shared.core.errors import ParameterError
from shared.core.rotations import quat_mul
from shared.models.hands import HandKinematics

# The human hand: a rose, bright against the 3-D view's dark background (`blueprint.SCENE_BACKGROUND`) and away in
# hue from every robot hand's colour below (a skin beige sat next to their tan and faded into the grey).
PRIMARY_COLOR = (240, 100, 110)
TARGET_COLORS = ((120, 160, 220), (140, 200, 140), (220, 170, 100), (185, 145, 220), (200, 200, 120))
# [m] the hand's name this far beyond its fingertips at the neutral pose (the hand frame's y points to the fingers):
# below the wrist, a forearm (the Shadow hand's) would cover it.
LABEL_GAP_Y = 0.03
FRAME_MARGIN = 0.02  # [m] around a hand's fingers in the view's framing

# Rerun's URDF loader names each geometry entity after its primitive; the archetype that carries its color.
_GEOMETRY_ARCHETYPES: dict[str, type[rr.Boxes3D | rr.Cylinders3D | rr.Ellipsoids3D | rr.Capsules3D]] = {
    "box": rr.Boxes3D,
    "cylinder": rr.Cylinders3D,
    "sphere": rr.Ellipsoids3D,
    "capsule": rr.Capsules3D,
}


def quat_from_rpy(rpy: np.ndarray) -> np.ndarray:
    """(N, 3) URDF roll-pitch-yaw [rad] (R = Rz(yaw) Ry(pitch) Rx(roll)) to (N, 4) quaternions, xyzw."""
    cr, cp, cy = np.cos(rpy / 2).T
    sr, sp, sy = np.sin(rpy / 2).T
    return np.stack(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ],
        axis=1,
    )


class HandModel:
    """One hand in the recording: its static content logged at construction, then poses as column batches.

    `offset_x` [m]: where its hand frame sits along the world's x (axes aligned with the world's).
    """

    def __init__(
        self, kin: HandKinematics, recording: rr.RecordingStream, *, offset_x: float, color: tuple[int, int, int]
    ):
        self.kin = kin
        self.name = kin.name
        self.offset_x = offset_x
        self.color = color
        self.label_position = np.array([0.0, float(kin.tip_positions(kin.neutral())[:, 1].max()) + LABEL_GAP_Y, 0.0])
        tree = self._log_static(recording)
        joints = []
        for name in kin.full_joint_names:
            joint = tree.get_joint_by_name(name)
            if joint is None:  # HandKinematics checked the URDF: this would be a Rerun parser disagreement
                raise ParameterError(f"{kin.config.urdf}: Rerun's URDF parser does not see joint {name!r}")
            joints.append(joint)
        n = len(joints)
        axes = np.array([j.axis for j in joints], dtype=float)
        axes /= np.linalg.norm(axes, axis=1, keepdims=True)
        self.q_origin = quat_from_rpy(np.array([j.origin_rpy for j in joints], dtype=float))  # (N, 4)
        # Joint rotation: q_origin ⊗ [axis sin(θ/2), cos(θ/2)] = cos(θ/2) q_origin + sin(θ/2) (q_origin ⊗ [axis, 0]).
        self.q_axis = quat_mul(self.q_origin, np.hstack([axes, np.zeros((n, 1))]))
        self.translations = np.array([j.origin_xyz for j in joints], dtype=float)
        self.parent_frames = [paths.link_frame(self.name, j.parent_link) for j in joints]
        self.child_frames = [paths.link_frame(self.name, j.child_link) for j in joints]
        self.n_joints = n

    # --- static content ------------------------------------------------------------------------------------

    def _log_static(self, rec: rr.RecordingStream) -> rru.UrdfTree:
        kin, name = self.kin, self.name
        tree = rru.UrdfTree.from_file_path(
            kin.config.urdf,
            paths.HANDS.strip("/"),  # Rerun 0.41 takes the prefix as ONE path part ("a/b" becomes "a\/b")
            frame_prefix=paths.frame_prefix(name),
            static_transform_entity_path=paths.hand_tf_static(name),
        )
        # The loader names the hand's entities after the URDF's <robot name>; handmap names them after the hand.
        loader_root, root = f"{paths.HANDS}/{tree.name}", paths.hand(name)
        stream = tree.stream()
        if loader_root != root:
            stream = stream.map(lambda c: _rerooted(c, loader_root, root))
        rec.send_chunks(stream)

        for link in kin.urdf.links:
            for path in tree.get_collision_geometry_paths(link) + tree.get_visual_geometry_paths(link):
                kind = path.split("/")[-3] if path.count("/") >= 3 else ""
                archetype = _GEOMETRY_ARCHETYPES.get(kind)
                if archetype is not None:
                    rec.log(_reroot(path, loader_root, root), archetype.from_fields(colors=[self.color]), static=True)

        # world -> hand frame (axes aligned with the world, hands side by side) -> URDF root link.
        frame = kin.config.frame
        r_t = frame.rotation.T
        rec.send_columns(
            paths.hand_placement(name),
            indexes=[],  # no time column: static rows
            columns=rr.Transform3D.columns(
                translation=[[self.offset_x, 0.0, 0.0], -r_t @ frame.origin],
                mat3x3=[np.eye(3), r_t],
                parent_frame=[paths.WORLD_FRAME, paths.hand_frame(name)],
                child_frame=[paths.hand_frame(name), paths.link_frame(name, kin.urdf.root_link)],
            ),
        )
        rec.log(
            paths.hand_label(name),
            rr.Points3D([self.label_position], labels=[name], radii=[0.001], colors=[self.color]),
            rr.CoordinateFrame(paths.hand_frame(name)),
            static=True,
        )
        return tree

    def bounds(self) -> Bounds:
        """Where the hand's fingers are in the world [m]: their joints at the zero pose, their tips over the joint
        range, the palm's centre (the hand frame's origin) and the label. Not the URDF's geometry: a forearm (the
        Shadow hand's, 0.25 m long) would make the hands small in the view and put the eye far from the fingers."""
        kin = self.kin
        poses = [kin.lower, kin.upper, kin.neutral(), 0.5 * (kin.lower + kin.upper)]
        zero = np.clip(np.zeros(len(kin.lower)), kin.lower, kin.upper)
        to_hand = kin.frame_kinematics().to_hand
        joints = [to_hand(kin.chain_points(zero, finger)) for finger in kin.fingers]
        points = np.vstack(
            [kin.tip_positions(q) for q in poses] + joints + [np.zeros((1, 3)), self.label_position[None]]
        )
        return Bounds.of(points + [self.offset_x, 0.0, 0.0], margin=FRAME_MARGIN)  # noqa: RUF005 (numpy broadcast)

    # --- poses ---------------------------------------------------------------------------------------------

    def quaternions(self, q_full: np.ndarray) -> np.ndarray:
        """(N, 4) joint rotations (joint origin ⊗ rotation about the axis) for the full joint vector [rad]."""
        half = 0.5 * q_full[:, None]
        return np.cos(half) * self.q_origin + np.sin(half) * self.q_axis

    def pose_columns(self, poses: list[tuple[int, np.ndarray]]) -> tuple[columns.Times, list]:
        """Rows of every joint for several (t_ns, quaternions) poses: one Rerun chunk instead of one per pose."""
        k, n = len(poses), self.n_joints
        times = columns.Times(np.repeat(np.array([t for t, _ in poses], dtype=np.int64), n))
        quats = np.concatenate([qs for _, qs in poses])
        constant = rr.Transform3D.columns(
            translation=np.tile(self.translations, (k, 1)),
            parent_frame=self.parent_frames * k,
            child_frame=self.child_frames * k,
        )
        return times, [*constant, columns.QUATERNION.vectors(quats, columns.unit_offsets(k * n))]


def _reroot(path: str, old: str, new: str) -> str:
    return new + path[len(old) :] if path == old or path.startswith(old + "/") else path


def _rerooted(chunk: Chunk, old: str, new: str) -> Chunk:
    path = _reroot(chunk.entity_path, old, new)
    return chunk if path == chunk.entity_path else chunk.with_entity_path(path)
