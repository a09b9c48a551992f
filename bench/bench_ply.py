"""Benchmark m3d2.io.ply on a synthetic house mesh: faces/s read and write, peak memory, ratio vs raw I/O.

The I/O baseline is ``np.fromfile`` of the same file as raw bytes (the floor any reader pays); plyfile with
``known_list_len`` is timed too as the library alternative. Each timing is the best of ``--repeats`` runs with
the file in the page cache. Usage::

    .venv/bin/python bench/bench_ply.py [--faces 2000000] [--ascii-faces 200000] [--repeats 3]
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np
import plyfile

from m3d2.io.ply import HouseMesh, faces_by_segment, read_house_ply, write_house_ply


def synthetic_mesh(num_faces: int, seed: int = 0) -> HouseMesh:
    """A random mesh with V = F / 2 vertices (the ratio of a closed triangle mesh) and ~2000 objects."""
    rng = np.random.default_rng(seed)
    num_vertices = max(num_faces // 2, 3)
    return HouseMesh(
        vertices=rng.uniform(-20, 20, (num_vertices, 3)).astype(np.float32),
        normals=rng.normal(size=(num_vertices, 3)).astype(np.float32),
        uv=rng.random((num_vertices, 2), dtype=np.float32),
        colors=rng.integers(0, 256, (num_vertices, 3), dtype=np.uint8),
        faces=rng.integers(0, num_vertices, (num_faces, 3), dtype=np.int32),
        material_id=rng.integers(0, 30_000_000, num_faces, dtype=np.int32),
        segment_id=rng.integers(-1, 2000, num_faces, dtype=np.int32),
        category_id=rng.integers(-1, 1660, num_faces, dtype=np.int32),
    )


def timed(fn, repeats: int) -> tuple[float, int, object]:
    """(best seconds over ``repeats`` untraced runs, peak traced bytes of one more run under tracemalloc, result).
    Timing and memory come from separate runs because tracemalloc slows Python-level allocations."""
    best, out = float("inf"), None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    tracemalloc.start()
    fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return best, peak, out


def plyfile_read(path: Path) -> HouseMesh:
    """plyfile's fast path (memory map + ``known_list_len``), then the same contiguous arrays read_house_ply
    returns (without its validation), so both do comparable work."""
    ply = plyfile.PlyData.read(str(path), known_list_len={"face": {"vertex_indices": 3}})
    v, f = ply["vertex"].data, ply["face"].data

    def cols(rec, names):
        return np.stack([rec[n] for n in names], axis=1)

    return HouseMesh(cols(v, ("x", "y", "z")), cols(v, ("nx", "ny", "nz")), cols(v, ("tx", "ty")),
                     cols(v, ("red", "green", "blue")), np.ascontiguousarray(f["vertex_indices"]),
                     f["material_id"], f["segment_id"], f["category_id"])


def report(name: str, seconds: float, peak: int, faces: int, baseline: float) -> None:
    print(f"{name:<34} {seconds * 1e3:9.1f} ms {faces / seconds / 1e6:9.2f} M faces/s "
          f"{peak / 2**20:9.1f} MiB peak {seconds / baseline:7.2f}x raw")


def bench(num_faces: int, binary: bool, repeats: int, folder: Path) -> None:
    mesh = synthetic_mesh(num_faces)
    path = folder / ("house_bin.ply" if binary else "house_ascii.ply")
    t_write, m_write, _ = timed(lambda: write_house_ply(path, mesh, binary=binary), repeats)
    size = path.stat().st_size
    t_raw, m_raw, _ = timed(lambda: np.fromfile(path, dtype=np.uint8), repeats)
    t_read, m_read, back = timed(lambda: read_house_ply(path), repeats)
    assert back == mesh
    kind = "binary" if binary else "ascii"
    print(f"\n{kind}: {num_faces:,} faces, {mesh.num_vertices:,} vertices, {size / 2**20:.1f} MiB")
    report("raw np.fromfile (baseline)", t_raw, m_raw, num_faces, t_raw)
    report(f"read_house_ply ({kind})", t_read, m_read, num_faces, t_raw)
    if binary:
        t_ply, m_ply, via_plyfile = timed(lambda: plyfile_read(path), repeats)
        assert via_plyfile == mesh
        report("plyfile mmap + same arrays", t_ply, m_ply, num_faces, t_raw)
    report(f"write_house_ply ({kind})", t_write, m_write, num_faces, t_raw)
    if binary:
        t_grp, m_grp, groups = timed(lambda: faces_by_segment(mesh), repeats)
        report(f"faces_by_segment ({len(groups)} groups)", t_grp, m_grp, num_faces, t_raw)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--faces", type=int, default=2_000_000, help="faces of the binary mesh")
    parser.add_argument("--ascii-faces", type=int, default=200_000, help="faces of the ASCII mesh (0: skip)")
    parser.add_argument("--repeats", type=int, default=3, help="runs per timing; the best is reported")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        bench(args.faces, True, args.repeats, Path(tmp))
        if args.ascii_faces:
            bench(args.ascii_faces, False, args.repeats, Path(tmp))
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"\nprocess max RSS {rss:.0f} MiB (includes the in-memory source mesh)")


if __name__ == "__main__":
    main()
