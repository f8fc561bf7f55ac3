"""From an image to the board's pose, its layout and the cable's centreline.

``image`` checks frames, ``board`` finds the board's quadrilateral, ``layout`` detects its
rectangular and elliptical components, ``cable`` segments the cable, ``skeleton``,
``crossings`` (with the bending costs of ``bending``) and ``trace`` order its skeleton into
centrelines, and ``pipeline`` runs them per frame (:class:`Detector`).
"""

from detection.board import find_board
from detection.image import check_image
from detection.layout import detect_layout, detect_layout_free
from detection.pipeline import Detector
from detection.trace import trace_mask

__all__ = ["Detector", "check_image", "detect_layout", "detect_layout_free", "find_board",
           "trace_mask"]
