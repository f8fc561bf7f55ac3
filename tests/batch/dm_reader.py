"""Read CVAT files with datumaro, a real client, in an interpreter of its own (its pins
conflict with this project's OpenCV, pandas and pyarrow; ``.ci/run`` installs it)."""

from __future__ import annotations

import os
import sys

import pytest


def datumaro_python() -> str:
    """Return an interpreter that has datumaro (``DATUMARO_PYTHON``, or this one), or skip."""
    env = os.environ.get("DATUMARO_PYTHON")
    if env:
        return env
    try:
        import datumaro  # noqa: F401
    except ImportError:
        pytest.skip("datumaro is not installed here; set DATUMARO_PYTHON to an interpreter "
                    "that has it (its pins conflict with this project's opencv/pandas/pyarrow)")
    return sys.executable


#: Prints, as JSON, what datumaro reads from the CVAT file named by its first argument.
DATUMARO_SCRIPT = """
import json, sys
import datumaro as dm
ds = dm.Dataset.import_from(sys.argv[1], "cvat")
labels = ds.categories()[dm.AnnotationType.label]
out = {"version": dm.__version__, "items": {}}
for item in ds:
    anns = []
    for a in item.annotations:
        d = {"type": a.type.name, "label": labels[a.label].name if a.label is not None else None,
             "attributes": {k: v for k, v in a.attributes.items()}}
        if a.type.name == "rotated_bbox":
            d["box"] = [a.cx, a.cy, a.w, a.h, a.r]
        elif hasattr(a, "points"):
            d["points"] = [float(v) for v in a.points]
        anns.append(d)
    out["items"][item.id] = anns
print(json.dumps(out))
"""
