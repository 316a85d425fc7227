"""Programming by demonstration: Riemannian TP-GMM, GMR and product of Gaussians.

Entry points: :meth:`TaskModel.fit`, :meth:`TaskModel.reproduce`, :class:`TaskTrajectory`;
the generic layer (:class:`TPGMM`, :class:`TaskFrame`, :class:`Manifold`) also handles
Euclidean data with general affine frames.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from flexauto._lazy import lazy_exports

if TYPE_CHECKING:
    from flexauto.geometry import qconj, qexp, qlog, qmul
    from flexauto.pbd.estimator import CovarianceEstimator
    from flexauto.pbd.frames import TaskFrame, frames_from_poses
    from flexauto.pbd.gmr import gmr
    from flexauto.pbd.manifold import Manifold
    from flexauto.pbd.model import TaskModel
    from flexauto.pbd.product import gaussian_product
    from flexauto.pbd.selection import Selection, select_components
    from flexauto.pbd.tpgmm import TPGMM
    from flexauto.pbd.trajectory import TaskTrajectory
    from flexauto.pbd.validation import HeldOut, frame_coverage, leave_one_out

__all__ = [
    "TPGMM",
    "CovarianceEstimator",
    "HeldOut",
    "Manifold",
    "Selection",
    "TaskFrame",
    "TaskModel",
    "TaskTrajectory",
    "frame_coverage",
    "frames_from_poses",
    "gaussian_product",
    "gmr",
    "leave_one_out",
    "qconj",
    "qexp",
    "qlog",
    "qmul",
    "select_components",
]

__getattr__, __dir__ = lazy_exports(__name__, __file__)
