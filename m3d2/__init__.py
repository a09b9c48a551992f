"""Matterport3D^2 toolkit: raw Matterport3D I/O, a procedural world, the dataset builder and evaluation."""

__version__ = "0.1.0"
