"""Camera calibration: the ROS calibration YAML, CameraInfo messages, and undistortion.

A calibration is the pinhole matrix K and the distortion coefficients D of one camera at one
image size. Frames are undistorted with the maps of ``cv2.initUndistortRectifyMap`` (the same
result as ``cv2.undistort`` with the same K as the new camera matrix), cached per calibration.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
from ruamel.yaml import YAML
from ruamel.yaml.error import YAMLError

from data.errors import InputError

FloatArray = npt.NDArray[np.float64]
ImageArray = npt.NDArray[np.uint8]

#: How many undistortion map pairs are kept (one per distinct calibration).
MAP_CACHE_SIZE = 8


class DistortionModel(StrEnum):
    """The distortion models of ROS ``camera_calibration`` that we undistort."""

    PLUMB_BOB = "plumb_bob"
    RATIONAL_POLYNOMIAL = "rational_polynomial"
    EQUIDISTANT = "equidistant"


#: Coefficient counts OpenCV accepts for each model.
_COEFF_COUNTS: dict[DistortionModel, tuple[int, ...]] = {
    DistortionModel.PLUMB_BOB: (4, 5),
    DistortionModel.RATIONAL_POLYNOMIAL: (5, 8, 12, 14),
    DistortionModel.EQUIDISTANT: (4,),
}


@dataclass(frozen=True, eq=False)
class CameraCalibration:
    """A camera's intrinsics at one image size.

    Attributes:
        width, height: the image size in pixels the calibration is for.
        K: (3, 3) float64 camera matrix, pixels.
        D: (N,) float64 distortion coefficients (OpenCV order: k1, k2, p1, p2[, k3, ...]).
        model: the distortion model.
        source: where it came from (a file path or a bag topic), for messages.
    """

    width: int
    height: int
    K: FloatArray
    D: FloatArray
    model: DistortionModel
    source: str = ""

    @property
    def is_identity(self) -> bool:
        """Return whether undistortion would leave an image as it is (all D zero)."""
        return not bool(np.any(self.D))

    def key(self) -> tuple[object, ...]:
        """Return a hashable key that is equal for equal calibrations."""
        return (self.width, self.height, self.model.value,
                self.K.tobytes(), self.D.tobytes())


def calibration_from_arrays(width: int, height: int, K: Any, D: Any, model: str,
                            source: str) -> CameraCalibration:
    """Build and check a calibration from array-likes; raise InputError naming the field."""
    if not (isinstance(width, int) and isinstance(height, int)) or width <= 0 or height <= 0:
        raise InputError(f"{source}: image size must be positive integers, got "
                         f"{width!r} x {height!r}")
    try:
        m = DistortionModel(model)
    except ValueError:
        valid = ", ".join(repr(v.value) for v in DistortionModel)
        raise InputError(f"{source}: distortion_model: unknown model {model!r}; expected one "
                         f"of {valid}") from None
    k = np.asarray(K, dtype=np.float64)
    if k.size != 9 or not np.all(np.isfinite(k)):
        raise InputError(f"{source}: camera_matrix: expected 9 finite numbers, got {K!r}")
    k = k.reshape(3, 3)
    if k[0, 0] <= 0 or k[1, 1] <= 0 or k[2, 2] != 1.0:
        raise InputError(f"{source}: camera_matrix: expected fx > 0, fy > 0 and K[2][2] = 1, "
                         f"got {k.tolist()!r}")
    d = np.asarray(D, dtype=np.float64).reshape(-1)
    if not np.all(np.isfinite(d)):
        raise InputError(f"{source}: distortion_coefficients: not all finite: {d.tolist()!r}")
    if d.size == 0 or not np.any(d):
        d = np.zeros(0)
    elif d.size not in _COEFF_COUNTS[m]:
        raise InputError(f"{source}: distortion_coefficients: {m.value} takes "
                         f"{' or '.join(map(str, _COEFF_COUNTS[m]))} numbers, got {d.size}")
    return CameraCalibration(width, height, k, d, m, source)


# --- the ROS camera_calibration YAML ---------------------------------------------------------


def _yaml_field(obj: Any, key: str, where: str) -> Any:
    if not isinstance(obj, dict):
        raise InputError(f"{where}: expected a mapping, got {obj!r}")
    if key not in obj:
        raise InputError(f"{where}: missing field {key!r}")
    return obj[key]


def _yaml_matrix(obj: Any, key: str, where: str, shape: tuple[int, int] | None) -> list[float]:
    w = f"{where}: {key}"
    mat = _yaml_field(obj, key, where)
    rows = _yaml_field(mat, "rows", w)
    cols = _yaml_field(mat, "cols", w)
    data = _yaml_field(mat, "data", w)
    if not isinstance(rows, int) or not isinstance(cols, int) or rows < 0 or cols < 0:
        raise InputError(f"{w}: rows and cols must be integers, got {rows!r} x {cols!r}")
    if shape is not None and (rows, cols) != shape:
        raise InputError(f"{w}: expected {shape[0]} x {shape[1]}, got {rows} x {cols}")
    if not isinstance(data, list) or len(data) != rows * cols:
        raise InputError(f"{w}.data: expected {rows * cols} numbers, got {data!r}")
    out: list[float] = []
    for n, v in enumerate(data):
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise InputError(f"{w}.data[{n}]: expected a finite number, got {v!r}")
        out.append(float(v))
    return out


def load_camera_file(path: str | Path) -> CameraCalibration:
    """Read a ROS ``camera_calibration`` YAML file (as written by ``cameracalibrator``).

    Fields used: ``image_width``, ``image_height``, ``camera_matrix`` and
    ``distortion_coefficients`` (each ``{rows, cols, data}``) and ``distortion_model``.

    Raises:
        InputError: naming the file and the field, for a missing or unreadable file, bad YAML,
            a missing field or a bad value.
    """
    p = Path(path)
    where = str(p)
    try:
        text = p.read_text("utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise InputError(f"{where}: cannot read camera file: {err}") from err
    try:
        obj = YAML(typ="safe", pure=True).load(text)
    except YAMLError as err:
        raise InputError(f"{where}: bad YAML: {err}") from err
    if not isinstance(obj, dict):
        raise InputError(f"{where}: expected a mapping at the top, got {obj!r}")
    width = _yaml_field(obj, "image_width", where)
    height = _yaml_field(obj, "image_height", where)
    if not isinstance(width, int) or isinstance(width, bool) or width <= 0:
        raise InputError(f"{where}: image_width: expected a positive integer, got {width!r}")
    if not isinstance(height, int) or isinstance(height, bool) or height <= 0:
        raise InputError(f"{where}: image_height: expected a positive integer, got {height!r}")
    K = _yaml_matrix(obj, "camera_matrix", where, (3, 3))
    model = obj.get("distortion_model", DistortionModel.PLUMB_BOB.value)
    if not isinstance(model, str):
        raise InputError(f"{where}: distortion_model: expected a string, got {model!r}")
    D = _yaml_matrix(obj, "distortion_coefficients", where, None)
    return calibration_from_arrays(width, height, K, D, model, where)


def calibration_from_camera_info(msg: Any, source: str) -> CameraCalibration | None:
    """Return the calibration in a deserialised ``sensor_msgs/CameraInfo``, or None.

    ROS1 messages name the fields ``K, D``, ROS2 ones ``k, d``. An uncalibrated camera
    publishes K all zero: that gives None (frames are then used as they are).

    Raises:
        InputError: for a calibrated message with a bad model or bad numbers.
    """
    K = getattr(msg, "k", None)
    if K is None:
        K = getattr(msg, "K", None)
    D = getattr(msg, "d", None)
    if D is None:
        D = getattr(msg, "D", None)
    if K is None or D is None:
        raise InputError(f"{source}: CameraInfo without K or D")
    k = np.asarray(K, dtype=np.float64)
    if k.size != 9 or not np.any(k):
        return None
    model = str(msg.distortion_model) or DistortionModel.PLUMB_BOB.value
    return calibration_from_arrays(int(msg.width), int(msg.height), k, D, model, source)


# --- undistortion ----------------------------------------------------------------------------

_MAPS: OrderedDict[tuple[object, ...], tuple[npt.NDArray[Any], npt.NDArray[Any]]] = OrderedDict()


def _maps(cal: CameraCalibration) -> tuple[npt.NDArray[Any], npt.NDArray[Any]]:
    key = cal.key()
    hit = _MAPS.get(key)
    if hit is not None:
        _MAPS.move_to_end(key)
        return hit
    size = (cal.width, cal.height)
    if cal.model is DistortionModel.EQUIDISTANT:
        maps = cv2.fisheye.initUndistortRectifyMap(
            cal.K, cal.D.reshape(4, 1), np.eye(3), cal.K, size, cv2.CV_16SC2)
    else:
        maps = cv2.initUndistortRectifyMap(cal.K, cal.D, None, cal.K, size, cv2.CV_16SC2)
    _MAPS[key] = (maps[0], maps[1])
    while len(_MAPS) > MAP_CACHE_SIZE:
        _MAPS.popitem(last=False)
    return maps[0], maps[1]


def undistort(image: ImageArray, cal: CameraCalibration) -> ImageArray | str:
    """Return ``image`` undistorted with ``cal``, or a reason string when they do not fit.

    Args:
        image: (H, W, 3) uint8 BGR, H = ``cal.height`` and W = ``cal.width``.

    Returns:
        (H, W, 3) uint8 BGR, the same pinhole camera matrix K without lens distortion
        (pixels that map from outside the source are black); the input itself when the
        calibration has no distortion.
    """
    h, w = image.shape[:2]
    if (w, h) != (cal.width, cal.height):
        return (f"calibration {cal.source} is for {cal.width}x{cal.height} images, "
                f"this image is {w}x{h}")
    if cal.is_identity:
        return image
    map1, map2 = _maps(cal)
    out: ImageArray = np.asarray(cv2.remap(image, map1, map2, cv2.INTER_LINEAR,
                                           borderMode=cv2.BORDER_CONSTANT), dtype=np.uint8)
    return out
