"""Raw Matterport3D formats: ``.house``, the house mesh ``.ply``, camera ``.conf`` and the undistorted images.

The names below are re-exported lazily (PEP 562): ``from m3d2.io import read_house`` imports only
``m3d2.io.house``, so modules that need just ``m3d2.io.atomic`` or ``m3d2.io.layout`` do not pay for OpenCV.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from m3d2.io.conf import CameraConf, ConfScan, format_conf, read_conf, write_conf
    from m3d2.io.house import (
        House,
        HouseCategory,
        HouseImage,
        HouseLevel,
        HouseObject,
        HousePanorama,
        HousePortal,
        HouseRegion,
        HouseSegment,
        HouseSurface,
        HouseVertex,
        format_house,
        read_house,
        write_house,
    )
    from m3d2.io.images import (
        DEPTH_UNITS_PER_METRE,
        HORIZONTAL_CAMERA,
        color_image_name,
        depth_image_name,
        depth_to_units,
        encode_jpeg,
        parse_image_name,
        read_color,
        read_depth,
        write_color,
        write_depth,
    )
    from m3d2.io.ply import HouseMesh, faces_by_segment, read_house_ply, write_house_ply

_EXPORTS = {
    "CameraConf": "m3d2.io.conf",
    "ConfScan": "m3d2.io.conf",
    "DEPTH_UNITS_PER_METRE": "m3d2.io.images",
    "HORIZONTAL_CAMERA": "m3d2.io.images",
    "House": "m3d2.io.house",
    "HouseCategory": "m3d2.io.house",
    "HouseImage": "m3d2.io.house",
    "HouseLevel": "m3d2.io.house",
    "HouseMesh": "m3d2.io.ply",
    "HouseObject": "m3d2.io.house",
    "HousePanorama": "m3d2.io.house",
    "HousePortal": "m3d2.io.house",
    "HouseRegion": "m3d2.io.house",
    "HouseSegment": "m3d2.io.house",
    "HouseSurface": "m3d2.io.house",
    "HouseVertex": "m3d2.io.house",
    "color_image_name": "m3d2.io.images",
    "depth_image_name": "m3d2.io.images",
    "depth_to_units": "m3d2.io.images",
    "encode_jpeg": "m3d2.io.images",
    "faces_by_segment": "m3d2.io.ply",
    "format_conf": "m3d2.io.conf",
    "format_house": "m3d2.io.house",
    "parse_image_name": "m3d2.io.images",
    "read_color": "m3d2.io.images",
    "read_conf": "m3d2.io.conf",
    "read_depth": "m3d2.io.images",
    "read_house": "m3d2.io.house",
    "read_house_ply": "m3d2.io.ply",
    "write_color": "m3d2.io.images",
    "write_conf": "m3d2.io.conf",
    "write_depth": "m3d2.io.images",
    "write_house": "m3d2.io.house",
    "write_house_ply": "m3d2.io.ply",
}

__all__ = [
    "DEPTH_UNITS_PER_METRE",
    "HORIZONTAL_CAMERA",
    "CameraConf",
    "ConfScan",
    "House",
    "HouseCategory",
    "HouseImage",
    "HouseLevel",
    "HouseMesh",
    "HouseObject",
    "HousePanorama",
    "HousePortal",
    "HouseRegion",
    "HouseSegment",
    "HouseSurface",
    "HouseVertex",
    "color_image_name",
    "depth_image_name",
    "depth_to_units",
    "encode_jpeg",
    "faces_by_segment",
    "format_conf",
    "format_house",
    "parse_image_name",
    "read_color",
    "read_conf",
    "read_depth",
    "read_house",
    "read_house_ply",
    "write_color",
    "write_conf",
    "write_depth",
    "write_house",
    "write_house_ply",
]


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'm3d2.io' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
