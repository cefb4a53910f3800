"""A hand's TF tree as foxglove.FrameTransforms, for Foxglove and ROS tools: the simulated target hands' (from
PyBullet's link poses, the sim service) and the primary hand's (from its kinematics, the source). One builder for
both, so that both trees are named and shaped alike."""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

import numpy as np

from shared.core.rotations import quat_mul

if TYPE_CHECKING:
    from shared.models.hands import HandKinematics

# [Hz] a hand's TF tree at most this often: a viewer's rate, not the command path's. A tree costs its publisher a
# few hundred µs, a tenth of a core at the command rate (docs/performance.md).
TF_RATE_HZ = 50.0


class LinkTree(Protocol):
    """A hand's links as a tree: what `HandTransforms.of` reads (`SimulatedHand`, `hands.LinkPoses`)."""

    hand: HandKinematics
    root_link: str
    link_names: tuple[str, ...]  # every link but the root, in the order of the link poses given to `build`
    link_parents: tuple[int, ...]  # each link's parent, an index into link_names (-1: the root link)
    root_pose: tuple[tuple[float, ...], tuple[float, ...]]  # the root link in the hand frame ([m], x y z w)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a × b of (N, 3) arrays (np.cross costs ~15 µs of overhead a call on ~20 rows; this ~3)."""
    ax, ay, az = a.T
    bx, by, bz = b.T
    return np.stack((ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx), axis=1)


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(N, 3) vectors `v` rotated by (N, 4) unit quaternions `q` (x, y, z, w)."""
    u, w = q[:, :3], q[:, 3:]
    t = 2.0 * _cross(u, v)
    return v + w * t + _cross(u, t)


def relative_poses(
    parent_p: np.ndarray, parent_q: np.ndarray, child_p: np.ndarray, child_q: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Each child's pose in its parent's frame, from both in one frame: (N, 3) [m] and (N, 4) x, y, z, w."""
    inverse = parent_q * np.array([-1.0, -1.0, -1.0, 1.0])
    return _rotate(inverse, child_p - parent_p), quat_mul(inverse, child_q)


class HandTransforms:
    """A hand's TF tree as foxglove.FrameTransforms, for Foxglove and ROS tools (`hand`: the frames' prefix):

    - `<hand>/<finger>_tip` under the hand frame `<hand>`: the fingertip points in the hand frame, as always;
    - `<hand>/<root link>` under `<hand>`, and every other link `<hand>/<link>` under its URDF parent link, its
      pose in the parent's frame. A link named like a fingertip frame (the built-in hands' `<finger>_tip` tip
      links) that is that fingertip's frame is not repeated: the fingertip transform is it (same pose). One that
      is not (a tip offset in hand.toml) is published as `<hand>/<link>_link`, so that no frame has two parents.

    The frame ids are encoded once; `build` computes the poses in their parents and writes the message's bytes."""

    def __init__(
        self,
        hand: str,
        fingers: tuple[str, ...],
        tip_links: tuple[str, ...],
        tip_is_link: tuple[bool, ...],
        root_link: str,
        link_names: tuple[str, ...],
        link_parents: tuple[int, ...],
        root_pose: tuple[tuple[float, ...], tuple[float, ...]],
    ):
        """`tip_links[i]`: finger i's tip link; `tip_is_link[i]`: its fingertip frame is that link's own frame;
        `link_parents[j]`: link j's parent link index (-1: `root_link`); `root_pose`: the root link in the hand
        frame ([m], x y z w)."""
        tips = {f"{f}_tip": (link, same) for f, link, same in zip(fingers, tip_links, tip_is_link)}
        names = []
        self.links = []  # indices of the links published, in message order after the tips
        for j, link in enumerate(link_names):
            if link in tips and tips[link] == (link, True):
                names.append(f"{hand}/{link}")  # published as the fingertip
                continue
            names.append(f"{hand}/{link}_link" if link in tips else f"{hand}/{link}")
            self.links.append(j)
        root = f"{hand}/{root_link}"
        frames = [(hand, f"{hand}/{f}_tip") for f in fingers] + [(hand, root)]
        frames += [(root if link_parents[j] < 0 else names[link_parents[j]], names[j]) for j in self.links]
        self.frames = tuple(frames)  # (parent, child) of each transform, in message order
        self._parents = np.array([link_parents[j] + 1 for j in self.links], dtype=np.intp)  # into [root, links...]
        self._root_p = np.array([root_pose[0]], dtype=float)
        self._root_q = np.array([root_pose[1]], dtype=float)
        self._links = np.array(self.links, dtype=np.intp)
        self._names = [_string(2, parent) + _string(3, child) for parent, child in frames]  # wire bytes
        self._numbers = np.zeros(len(frames), _NUMBERS)  # each transform's translation and rotation, wire bytes
        for field, value in _NUMBER_TAGS.items():
            self._numbers[field] = value

    @classmethod
    def of(cls, tree: LinkTree, prefix: str | None = None) -> HandTransforms:
        """The tree of `tree`'s hand, its frames named `<prefix>/<link>` under `<prefix>` (default: the hand's
        name; the primary hand's are `ph/<link>` under `ph`)."""
        fingers = tree.hand.config.fingers
        return cls(
            tree.hand.name if prefix is None else prefix,
            tree.hand.fingers,
            tuple(f.tip for f in fingers),
            tuple(f.tip_frame == f.tip for f in fingers),
            tree.root_link,
            tree.link_names,
            tree.link_parents,
            tree.root_pose,
        )

    def build(
        self,
        tip_p: np.ndarray,
        tip_q: np.ndarray,
        link_p: np.ndarray,
        link_q: np.ndarray,
        stamp_ns: int,
    ) -> bytes:
        """The message for one state: fingertip and link poses in the hand frame ((F, 3), (F, 4), (L, 3), (L, 4);
        [m], x y z w), stamped `stamp_ns` [ns]."""
        all_p = np.concatenate((self._root_p, link_p))
        all_q = np.concatenate((self._root_q, link_q))
        rel_p, rel_q = relative_poses(
            all_p[self._parents], all_q[self._parents], link_p[self._links], link_q[self._links]
        )
        numbers = self._numbers
        numbers["x"], numbers["y"], numbers["z"] = np.concatenate((tip_p, self._root_p, rel_p)).T
        numbers["qx"], numbers["qy"], numbers["qz"], numbers["qw"] = np.concatenate((tip_q, self._root_q, rel_q)).T
        return self._serialize(stamp_ns)

    def _serialize(self, stamp_ns: int) -> bytes:
        """FrameTransforms' wire bytes, written here rather than through protobuf's fields (~9 field writes a
        transform were most of a tree's cost): each transform is its timestamp, its frame ids (bytes made once)
        and its numbers (`_numbers`' rows, whose layout is that of the Vector3 and Quaternion messages, every
        field written). What protobuf parses to the same message; zero values are written, not left out."""
        seconds, nanos = divmod(stamp_ns, 1_000_000_000)
        stamp = (b"\x08" + _varint(seconds) if seconds else b"") + (b"\x10" + _varint(nanos) if nanos else b"")
        stamp = b"\x0a" + _varint(len(stamp)) + stamp
        size = _NUMBERS.itemsize
        blob = self._numbers.tobytes()
        parts: list[bytes] = []
        for i, names in enumerate(self._names):
            parts += (b"\x0a", _varint(len(stamp) + len(names) + size), stamp, names, blob[i * size : (i + 1) * size])
        return b"".join(parts)


def _varint(value: int) -> bytes:
    """A non-negative integer as a protobuf varint."""
    out = bytearray()
    while value > 0x7F:
        out.append(value & 0x7F | 0x80)
        value >>= 7
    out.append(value)
    return bytes(out)


def _string(field: int, text: str) -> bytes:
    data = text.encode()
    return bytes([field << 3 | 2]) + _varint(len(data)) + data


# A FrameTransform's translation (field 4, a Vector3 of 3 doubles) and rotation (field 5, a Quaternion of 4), as
# they stand on the wire: tag, length, then a tag and 8 little-endian bytes per double (fields 1, 2, 3(, 4)).
_NUMBERS = np.dtype(
    [("translation", "u1"), ("translation_len", "u1")]
    + [(f"{name}{part}", kind) for name in "xyz" for part, kind in (("_tag", "u1"), ("", "<f8"))]
    + [("rotation", "u1"), ("rotation_len", "u1")]
    + [(f"q{name}{part}", kind) for name in "xyzw" for part, kind in (("_tag", "u1"), ("", "<f8"))]
)
_NUMBER_TAGS = {
    "translation": 4 << 3 | 2,
    "translation_len": 3 * 9,
    **{f"{name}_tag": (i + 1) << 3 | 1 for i, name in enumerate("xyz")},
    "rotation": 5 << 3 | 2,
    "rotation_len": 4 * 9,
    **{f"q{name}_tag": (i + 1) << 3 | 1 for i, name in enumerate("xyzw")},
}
