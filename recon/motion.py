"""A motion of our 17-joint skeleton: root path and local rotations over frames."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .kinematics import forward_kinematics
from .skeleton import JOINTS, Skeleton


@dataclass(frozen=True)
class Motion:
    """Root trajectory and local joint rotations of one clip.

    Attributes
    ----------
    skeleton : Skeleton
    root_positions : ndarray, shape (F, 3), metres, world (Y up) unless stated
    local_rotations : ndarray, shape (F, 17, 3), rotation vectors in radians, each
        joint relative to its parent's LCS (root: relative to the world axes)
    fps : float
    """

    skeleton: Skeleton
    root_positions: np.ndarray = field(repr=False)
    local_rotations: np.ndarray = field(repr=False)
    fps: float = 20.0

    def __post_init__(self) -> None:
        root = np.array(self.root_positions, dtype=float)
        rot = np.array(self.local_rotations, dtype=float)
        if root.ndim != 2 or root.shape[1] != 3:
            raise ValueError(f"root_positions must have shape (F, 3), got {root.shape}")
        if rot.shape != (root.shape[0], len(JOINTS), 3):
            raise ValueError(f"local_rotations must have shape ({root.shape[0]}, 17, 3), "
                             f"got {rot.shape}")
        if not self.fps > 0:
            raise ValueError(f"fps must be positive, got {self.fps}")
        for arr in (root, rot):
            arr.setflags(write=False)
        object.__setattr__(self, "root_positions", root)
        object.__setattr__(self, "local_rotations", rot)

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return self.root_positions.shape[0]

    def positions(self) -> np.ndarray:
        """Return joint positions, shape (F, 17, 3), metres, by forward kinematics."""
        return forward_kinematics(self.skeleton, self.root_positions, self.local_rotations)
