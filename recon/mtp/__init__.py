"""The Motion Trend Prediction reconstructor (the paper's Section 4) and our additions.

Modules: :mod:`.weights` (DF weights, TOML), :mod:`.topology` (solving order),
:mod:`.deviation` (DF terms), :mod:`.translate` (pelvis, Eqs. 6-9), :mod:`.solve`
(per-joint search), :mod:`.sequence` (frame loop, ``iter_reconstruct``), :mod:`.init`
and :mod:`.auto` (first frame), :mod:`.filter`, :mod:`.report`.
"""

from .init import (FirstFrame, FirstFrameError, auto_init, first_frame_from_3d,
                   first_frame_from_pose_file, write_pose_file)
from .sequence import iter_reconstruct
from .solve import MODES, FrameFit
from .weights import DEFAULT_WEIGHTS, Weights, load_weights, save_weights

__all__ = ["FirstFrame", "FirstFrameError", "auto_init", "first_frame_from_3d",
           "first_frame_from_pose_file", "write_pose_file", "iter_reconstruct", "MODES",
           "FrameFit", "DEFAULT_WEIGHTS", "Weights", "load_weights", "save_weights"]
