"""Test header: the versions of the libraries the results depend on."""

from __future__ import annotations

import os

import cv2
import numpy as np
import shapely
import skimage
from hypothesis import settings


def pytest_report_header() -> list[str]:
    return [
        f"numpy {np.__version__}, OpenCV {cv2.__version__}, scikit-image {skimage.__version__}, "
        f"shapely {shapely.__version__} (GEOS {shapely.geos_version_string})"
    ]


# Property tests in CI: derandomised and without the example database, so a run is
# reproducible.
settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")
