"""Test header: the versions of the libraries the results depend on."""

from __future__ import annotations

import cv2
import numpy as np
import shapely
import skimage


def pytest_report_header() -> list[str]:
    return [
        f"numpy {np.__version__}, OpenCV {cv2.__version__}, scikit-image {skimage.__version__}, "
        f"shapely {shapely.__version__} (GEOS {shapely.geos_version_string})"
    ]
