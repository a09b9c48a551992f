"""The ``m3d2`` command line."""

from __future__ import annotations

from m3d2.commands import dispatch

COMMANDS = {
    "synth": ("m3d2.synth.cli", "write a procedural world in the raw Matterport3D formats"),
    "check": ("m3d2.io.check", "parse raw files (.house, .ply, .conf, connectivity, tasks) with the strict readers"),
    "build": ("m3d2.builder.cli", "build Matterport3D^2 shards (boxes, visibility, Parquet + MCAP) from raw scans"),
    "validate": ("m3d2.shards.validate", "check a build: schemas, checksums, references, finite values"),
    "stats": ("m3d2.shards.stats", "print the statistics table of a build, or (--tasks WORLD) of a navigation world"),
    "show": ("m3d2.shards.show", "draw one viewpoint: BEV boxes and frusta beside the six images"),
    "export": ("m3d2.shards.export", "export a build to other toolkits' formats (mmdetection3d v2 / legacy infos)"),
    "eval": ("m3d2.eval.cli", "score 3D detections against a build (AP/AR at IoU 0.25 and 0.50)"),
}


def main(argv=None) -> int:
    return dispatch("m3d2", "Matterport3D^2 dataset toolkit.", COMMANDS, argv)


if __name__ == "__main__":
    raise SystemExit(main())
