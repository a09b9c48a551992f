"""The malformed-input corpus of ``tests/data/malformed/``: each case is a small valid file with one defect.

``python tests/malformed_corpus.py`` rewrites the generated files and ``expected.txt`` (one line per file: the
line ``m3d2 check`` prints for it, with the path relative to the corpus folder); ``test_malformed_corpus.py``
checks that the committed folder equals what this module generates and that one ``m3d2 check`` run reports every
file with exactly its expected line. Three older files (``bad_object.house``, ``quad_face.ply``,
``scan_before_intrinsics.conf``) are hand-written and kept as they are.
"""

from __future__ import annotations

import json
import struct
import sys
import zlib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).parent / "data" / "malformed"
HAND_WRITTEN = ("bad_object.house", "quad_face.ply", "scan_before_intrinsics.conf")
SCAN = "aaaaaaaaaaa"  # 11 characters like a real scan id
VP = "0123456789abcdef0123456789abcdef"
BIG = "9" * 5000  # past Python's int-string limit (4300 digits)
HUGE_FLOAT_INT = "1" + "0" * 309  # a JSON integer too large for a float


def house_text() -> str:
    """A valid one-room house: one panorama with one image, one category, one object, one segment."""
    from m3d2.io.house import (
        House,
        HouseCategory,
        HouseImage,
        HouseLevel,
        HouseObject,
        HousePanorama,
        HouseRegion,
        HouseSegment,
        format_house,
    )

    K = [[500.0, 0.0, 32.0], [0.0, 500.0, 24.0], [0.0, 0.0, 1.0]]
    house = House(
        name="corpus", label=None, bbox_lo=(0.0, 0.0, 0.0), bbox_hi=(4.0, 4.0, 3.0),
        levels=[HouseLevel(0, 1, None, (2.0, 2.0, 1.5), (0.0, 0.0, 0.0), (4.0, 4.0, 3.0))],
        regions=[HouseRegion(0, 0, "b", (2.0, 2.0, 1.5), (0.0, 0.0, 0.0), (4.0, 4.0, 3.0), 3.0)],
        portals=[], surfaces=[], vertices=[],
        panoramas=[HousePanorama("pano0", 0, 0, (1.0, 1.0, 1.5)), HousePanorama("pano1", 1, 0, (3.0, 1.0, 1.5))],
        images=[HouseImage(0, 0, "pano0", 1, 0, np.eye(4), K, 64, 48, (1.0, 1.0, 1.5))],
        categories=[HouseCategory(0, 3, "chair", 3, "chair")],
        objects=[HouseObject(0, 0, 0, (2.0, 2.0, 0.5), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.3, 0.3, 0.5))],
        segments=[HouseSegment(0, 0, 7, 0.5, (2.0, 2.0, 0.5), (1.7, 1.7, 0.0), (2.3, 2.3, 1.0))],
    )
    return format_house(house)


def set_token(text: str, letter: str, token: int, value: str, nth: int = 0) -> str:
    """``text`` with token ``token`` (0 = the letter) of the ``nth`` line of kind ``letter`` set to ``value``."""
    lines = text.split("\n")
    hits = [i for i, line in enumerate(lines) if line.split()[:1] == [letter]]
    tokens = lines[hits[nth]].split()
    tokens[token] = value
    lines[hits[nth]] = " ".join(tokens)
    return "\n".join(lines)


def conf_text() -> str:
    from m3d2.io.conf import CameraConf, ConfScan, format_conf

    pose = np.eye(4)
    pose[:3, 3] = (1.0, 1.0, 1.5)
    K = [[500.0, 0.0, 32.0], [0.0, 500.0, 24.0], [0.0, 0.0, 1.0]]
    return format_conf(CameraConf([ConfScan("pano0_d1_0.png", "pano0_i1_0.jpg", K, pose)]))


def ply_header(vertex_props: list[str], count: str = "0") -> bytes:
    lines = ["ply", "format ascii 1.0", f"element vertex {count}"]
    lines += [f"property float {n}" for n in vertex_props] + [f"property uchar {n}" for n in ("red", "green", "blue")]
    lines += ["element face 0", "property list uchar int vertex_indices"]
    lines += [f"property int {n}" for n in ("material_id", "segment_id", "category_id")]
    return ("\n".join(lines + ["end_header"]) + "\n").encode()


def r2r_entry(**changes) -> dict:
    entry = {"distance": 2.0, "scan": SCAN, "path_id": 1, "path": [VP, VP[::-1]], "heading": 0.5,
             "instructions": ["Walk ahead."]}
    entry.update(changes)
    return entry


def png_chunk(kind: bytes, body: bytes) -> bytes:
    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))


def png_ihdr(width: int, height: int) -> bytes:
    return b"\x89PNG\r\n\x1a\n" + png_chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 16, 0, 0, 0, 0))


def jpeg_bytes() -> bytes:
    from m3d2.io.images import encode_jpeg

    return encode_jpeg(np.random.default_rng(0).integers(0, 255, (48, 64, 3), dtype=np.uint8))


def cases() -> dict[str, tuple[bytes, str]]:
    """relative path -> (file bytes, expected message after the path)."""
    house, conf = house_text(), conf_text()
    r2r = [r2r_entry()]
    jpeg = jpeg_bytes()
    out = {
        "house_non_ascii.house": (set_token(house, "R", 4, "b\xe9").encode("latin-1"),
                                  "4: field 'encoding': expected ASCII text, got 'byte 0xe9'"),
        "house_5000_digit_index.house": (set_token(house, "O", 2, BIG).encode(),
                                         f"9: field 'O region': expected an integer (at most 18 digits), "
                                         f"got '{BIG[:77]}...'"),
        "house_camera_3.house": (set_token(house, "I", 4, "3").encode(),
                                 "7: field 'I camera': expected a camera index in 0..2, got '3'"),
        "house_image_width_0.house": (set_token(house, "I", 31, "0").encode(),
                                      "7: field 'I width': expected a positive number of pixels, got '0'"),
        "house_duplicate_panorama.house": (set_token(house, "P", 1, "pano0", nth=1).encode(),
                                           "6: field 'P name': expected a unique panorama name (also line 5), "
                                           "got 'pano0'"),
        "house_zero_axis.house": (" ".join(set_token(house, "O", 6, "0.0").split(" ")).replace(
            "1.0 0.0 0.0 0.0 1.0 0.0 0.3", "0.0 0.0 0.0 0.0 1.0 0.0 0.3").encode(),
            "9: field 'O axis0': expected a non-zero axis, got '0.0 0.0 0.0'"),
        "house_mpcat40_99.house": (set_token(house, "C", 4, "99").encode(),
                                   "8: field 'C mpcat40_index': expected an mpcat40 index in 0..41, got '99'"),
        "conf_non_ascii.conf": (conf.replace("dataset matterport", "dataset matterp\xf6rt").encode("latin-1"),
                                "1: field 'encoding': expected ASCII text, got 'byte 0xf6'"),
        "conf_5000_digit_n_images.conf": (conf.replace("n_images 1", f"n_images {BIG}").encode(),
                                          f"2: field 'n_images': expected 1 (the number of scan lines), "
                                          f"got '{BIG[:77]}...'"),
        "conf_non_rigid_pose.conf": (conf.replace("pano0_i1_0.jpg 1.0", "pano0_i1_0.jpg 2.0").encode(),
                                     "7: field 'scan cam_to_world': expected a rigid pose (rotation orthonormal "
                                     "with det 1 within 0.001), got '2.0 0.0 0.0 1.0 0.0 1.0 0.0 1.0 0.0 0.0 1.0 "
                                     "1.5'"),
        "ply_repeated_property.ply": (ply_header(["x", "y", "z", "nx", "ny", "nz", "tx", "ty", "x"]),
                                      "12: field 'vertex x': expected each property name once in an element, "
                                      "got 'a repeat'"),
        "ply_5000_digit_count.ply": (ply_header(["x", "y", "z", "nx", "ny", "nz", "tx", "ty"], BIG),
                                     "3: field 'element': expected 'element <name> <count>' (count of at most 18 "
                                     f"digits), got 'element vertex {BIG[:62]}...'"),
        "R2R_non_utf8.json": (json.dumps(r2r).replace("Walk", "W\\u00e9lk").replace("\\u00e9", "\xe9")
                              .encode("latin-1"), "1: field 'encoding': expected UTF-8 text, got 'byte 0xe9'"),
        "R2R_309_digit_heading.json": (json.dumps(r2r).replace("0.5", HUGE_FLOAT_INT).encode(),
                                       "field '[0].heading (path_id 1)': expected a finite number (radians), got "
                                       f"'{HUGE_FLOAT_INT[:77]}...'"),
        "R2R_5000_digit_path_id.json": (json.dumps(r2r).replace('"path_id": 1', f'"path_id": {BIG}').encode(),
                                        "field 'json': expected integers of at most 4300 digits, got 'a longer one'"),
        "R2R_deep_nesting.json": (b"[" * 100000, "field 'json': expected JSON nested less deeply than the "
                                                 "recursion limit, got 'deeper nesting'"),
        "R2R_negative_distance.json": (json.dumps([r2r_entry(distance=-1.0)]).encode(),
                                       "field '[0].distance (path_id 1)': expected a finite number of metres >= 0, "
                                       "got '-1.0'"),
        "REVERIE_no_path_id_no_id.json": (json.dumps([{k: v for k, v in r2r_entry().items() if k != "path_id"}])
                                          .encode(), "field '[0].path_id': expected an integer (or, without it, a "
                                                     "non-empty string 'id')"),
        "bad_byte_connectivity.json": (b'[{"image_id": "\xff"}]',
                                       "1: field 'encoding': expected UTF-8 text, got 'byte 0xff'"),
        "huge_pose_connectivity.json": (json.dumps([{"image_id": VP, "pose": [1] * 15 + [1],
                                                     "included": True, "visible": [False], "unobstructed": [False],
                                                     "height": 1.5}]).replace("[1, 1", f"[{HUGE_FLOAT_INT}, 1", 1)
                                        .encode(), "field '[0].pose': expected 16 finite numbers (row-major 4x4), "
                                                   f"got '[{HUGE_FLOAT_INT[:76]}...'"),
        "bboxes_bad_byte/BBoxes.json": (b'{"' + SCAN.encode() + b'_\xfe": {}}',
                                        "1: field 'encoding': expected UTF-8 text, got 'byte 0xfe'"),
        f"BBox/{SCAN}_{VP}.json": (json.dumps({"another": {}}).encode(),
                                   f"field 'root': expected the key '{VP}' (the viewpoint of the file name), "
                                   "got 'another'"),
        "scans_bad_byte/scans.txt": (f"{SCAN}\n".encode() + b"bbb\x80bbbbbbb\n",
                                     "2: field 'encoding': expected UTF-8 text, got 'byte 0x80'"),
        "png_chunk_claims_2gib_d1_0.png": (png_ihdr(64, 48) + struct.pack(">I", 2**31 - 1) + b"IDAT" + b"\0" * 64,
                                           "field 'PNG chunk 'IDAT' length': expected at most the 60 bytes left "
                                           "in the file, got '2147483647'"),
        "png_claims_32768x32768_d1_0.png": (png_ihdr(32768, 32768) + png_chunk(b"IDAT", zlib.compress(b"\0" * 64))
                                            + png_chunk(b"IEND", b""), "field 'PNG IDAT': expected enough "
                                            "compressed data for 32768x32768 pixels, got '12 bytes'"),
        "jpeg_truncated_i1_0.jpg": (jpeg[: len(jpeg) // 2], "field 'colour image': expected a complete JPEG "
                                                           "(end-of-image marker), got 'truncated data'"),
    }
    return out


def expected_lines() -> dict[str, str]:
    """relative path -> expected message (after ``path:``) of every corpus file, hand-written ones included."""
    lines = {name: message for name, (_, message) in cases().items()}
    lines["bad_object.house"] = "4: field 'O center': expected a finite number, got 'nan'"
    lines["quad_face.ply"] = "26: field 'face vertex_indices': expected a triangle (3 indices), got '4'"
    lines["scan_before_intrinsics.conf"] = ("6: field 'scan': expected an intrinsics_matrix line before the first "
                                            "scan, got 'scan'")
    return dict(sorted(lines.items()))


def check_line(name: str, message: str) -> str:
    """The line ``m3d2 check`` prints for ``name``: ``name:<line>: ...`` or ``name: field ...``."""
    return f"{name}:{message}" if message[0].isdigit() else f"{name}: {message}"


def write_corpus(root: Path = ROOT) -> None:
    """(Re)write the generated files and ``expected.txt`` under ``root``."""
    for name, (data, _) in cases().items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
    text = "".join(f"{check_line(name, message)}\n" for name, message in expected_lines().items())
    (root / "expected.txt").write_text(text, encoding="utf-8")


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    write_corpus(Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT)
