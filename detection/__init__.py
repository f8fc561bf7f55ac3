"""From an image to the board's pose, its layout and the cable's centreline.

``image`` checks frames, ``board`` finds the board's quadrilateral, ``layout`` detects its
rectangular and elliptical components, ``cable`` segments the cable, ``skeleton`` and
``trace`` order its skeleton into centrelines, and ``pipeline`` runs them per frame.
"""

__all__: list[str] = []
