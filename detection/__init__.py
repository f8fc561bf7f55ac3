"""From an image to the board's pose, its layout and the cable's centreline.

``image`` checks frames, ``board`` finds the board's quadrilateral, ``layout`` detects its
rectangular and elliptical components, ``cable`` segments the cable by colour (``contrast``
a light one by its shading, ``pieces`` the shape filters), ``thinning`` cleans and thins its
mask, ``skeleton``, ``crossings`` (with the bending costs of ``bending``, the shared lanes
of ``lanes`` and the touching cables of ``kisses``), ``trace`` and ``gaps`` order the
skeleton into centrelines, ``search`` and ``assemble`` place them on the board, ``pipeline``
runs them per frame (:class:`Detector`), and ``photo`` traces the cables of any photo
without a board (:func:`trace_image`).
"""

from detection.board import find_board
from detection.image import check_image
from detection.layout import detect_layout, detect_layout_free
from detection.photo import trace_image
from detection.pipeline import Detector
from detection.trace import trace_mask

__all__ = ["Detector", "check_image", "detect_layout", "detect_layout_free", "find_board",
           "trace_image", "trace_mask"]
