"""Task frames: where the model's local coordinate systems sit in the world.

A :class:`TaskFrame` maps local to world coordinates with ``x_world = A @ x_local + b`` on the
Euclidean "position" block and ``q_world = q_frame ⊗ q_local`` on the quaternion block; other
blocks (time, extra dimensions such as ``grip``) are left as they are. ``A`` may be any
invertible matrix (Calinon's affine frames, scaled or reflected); for a pose frame it is the
rotation matrix of ``q_frame``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from flexauto.errors import PbdError
from flexauto.geometry import SE3, qconj, qmul
from flexauto.pbd.manifold import Manifold

__all__ = ["TaskFrame", "frames_from_poses"]


@dataclass(frozen=True, eq=False)
class TaskFrame:
    """One task frame.

    Attributes:
        A: Linear part acting on the position block.  # (n, n)
        b: Origin in the world [m].  # (n,)
        quaternion: Rotation ``(w, x, y, z)`` for the S^3 block, or ``None`` (Euclidean model).
    """

    A: np.ndarray
    b: np.ndarray
    quaternion: np.ndarray | None = None

    def __post_init__(self) -> None:
        A = np.array(self.A, dtype=float)
        b = np.array(self.b, dtype=float).reshape(-1)
        if A.shape != (b.size, b.size) or abs(np.linalg.det(A)) < 1e-12:
            raise PbdError(f"task frame needs an invertible {b.size}x{b.size} A, got {A.shape}")
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "b", b)
        if self.quaternion is not None:
            q = np.array(self.quaternion, dtype=float).reshape(4)
            object.__setattr__(self, "quaternion", q / np.linalg.norm(q))

    @classmethod
    def from_affine(cls, A: npt.ArrayLike, b: npt.ArrayLike) -> TaskFrame:
        """A Euclidean frame ``x_world = A @ x_local + b`` (Calinon's ``p(m).A``, ``p(m).b``)."""
        return cls(np.asarray(A, dtype=float), np.asarray(b, dtype=float))

    @classmethod
    def from_se3(cls, pose: SE3) -> TaskFrame:
        """A pose frame (position and orientation in the world)."""
        return cls(pose.rotation, pose.translation, pose.quaternion)

    def _position_block(self, manifold: Manifold, block: int) -> tuple[slice, slice]:
        kind, a, d = manifold.blocks()[block]
        if kind != "R" or a.stop - a.start != self.b.size:
            raise PbdError(
                f"frame of dimension {self.b.size} does not fit block {block} of the model "
                f"(sizes {manifold.sizes})"
            )
        return a, d

    def to_local(self, manifold: Manifold, x: np.ndarray, block: int = 1) -> np.ndarray:
        """World points to local coordinates; ``block`` is the position block's index.

        Shapes: ``(N, A) -> (N, A)``.
        """
        out = np.array(x, dtype=float)
        a, _ = self._position_block(manifold, block)
        out[:, a] = np.linalg.solve(self.A, (x[:, a] - self.b).T).T
        for kind, s, _d in manifold.blocks():
            if kind == "S3" and self.quaternion is not None:
                out[:, s] = qmul(qconj(self.quaternion), x[:, s])
        return out

    def to_world(
        self, manifold: Manifold, mu: np.ndarray, sigma: np.ndarray, block: int = 0
    ) -> tuple[np.ndarray, np.ndarray]:
        """Local Gaussians to the world.

        S^3 tangent coordinates are body-frame coordinates, which left multiplication by the
        frame rotation leaves unchanged, so only the position block of the covariance turns.

        Args:
            manifold: The manifold of ``mu`` (time block excluded).
            mu: Local means.  # (T, A)
            sigma: Local covariances.  # (T, d, d)
            block: Index of the position block in ``manifold``.

        Returns:
            World means and covariances, same shapes.
        """
        mu_w = np.array(mu, dtype=float)
        a, d = self._position_block(manifold, block)
        mu_w[:, a] = mu[:, a] @ self.A.T + self.b
        for kind, s, _d in manifold.blocks():
            if kind == "S3" and self.quaternion is not None:
                mu_w[:, s] = qmul(self.quaternion, mu[:, s])
        J = np.eye(manifold.tangent_dim)
        J[d, d] = self.A
        return mu_w, J @ sigma @ J.T

    def __repr__(self) -> str:
        b = np.array2string(self.b, precision=4, suppress_small=True)
        if self.quaternion is None:
            return f"TaskFrame(b={b}, det(A)={np.linalg.det(self.A):.4g})"
        q = np.array2string(self.quaternion, precision=4, suppress_small=True)
        return f"TaskFrame(b={b}, quaternion_wxyz={q})"


def frames_from_poses(poses: Mapping[str, SE3], names: tuple[str, ...]) -> list[TaskFrame]:
    """Pose frames in the model's order; a missing or extra name is a :class:`PbdError`."""
    missing = [n for n in names if n not in poses]
    extra = [n for n in poses if n not in names]
    if missing or extra:
        raise PbdError(
            f"frames do not match the model: missing {missing}, unknown {extra}; "
            f"the model needs exactly {list(names)}"
        )
    return [TaskFrame.from_se3(poses[n]) for n in names]
