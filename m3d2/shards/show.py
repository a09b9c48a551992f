"""``m3d2 show DIR --scan S [--viewpoint V] -o out.png``: draw one viewpoint of a build (see m3d2.shards.render)."""

from __future__ import annotations

import io

from m3d2.errors import InputError
from m3d2.io.atomic import write_bytes_atomic
from m3d2.shards.reader import ShardReader
from m3d2.shards.render import viewpoint_figure


def render_viewpoint(root, scan: str, viewpoint: str | None = None, scans_root=None, extent: float | None = None
                     ) -> tuple[bytes, str]:
    """PNG bytes of the picture of ``scan`` / ``viewpoint`` (default: the scan's viewpoint with the most boxes)
    and the viewpoint drawn."""

    reader = ShardReader(root, scans_root=scans_root)
    keys = [k for k in reader.keys() if k[0] == scan]
    if not keys:
        scans = ", ".join(sorted({k[0] for k in reader.keys()}))
        raise InputError(f"--scan {scan}: not in the build {root} (scans: {scans})")
    if viewpoint is None:
        viewpoint = max(keys, key=lambda k: (len(reader.sample(*k, images=False).boxes), k[1]))[1]
    elif (scan, viewpoint) not in keys:
        raise InputError(f"--viewpoint {viewpoint}: not a viewpoint of scan {scan} in {root}")
    sample = reader.sample(scan, viewpoint, images=True)
    fig = viewpoint_figure(sample, reader.image_sizes(scan, viewpoint), extent=extent)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight", metadata={"Software": None})
    return buf.getvalue(), viewpoint


def add_arguments(p) -> None:
    p.add_argument("root", metavar="DIR", help="build folder written by 'm3d2 build'")
    p.add_argument("--scan", required=True, help="scan id")
    p.add_argument("--viewpoint", help="viewpoint name (default: the viewpoint of the scan with the most boxes)")
    p.add_argument("-o", "--output", required=True, help="PNG file to write")
    p.add_argument("--extent", type=float, help="half width of the BEV plot in metres (default: fits the boxes)")
    p.add_argument("--scans-root", "--scans", dest="scans_root", metavar="DIR",
                   help="where the source scans are now (default: the --scans of the build, relative to DIR)")


def run(args) -> int:
    png, viewpoint = render_viewpoint(args.root, args.scan, args.viewpoint, args.scans_root, args.extent)
    write_bytes_atomic(args.output, png)
    print(f"wrote {args.output} ({args.scan} / {viewpoint})")
    return 0
