"""Reading a Matterport3D^2 build: the shard reader and the ``validate``, ``stats``, ``show``, ``export`` commands."""

from m3d2.shards.reader import ShardReader, ViewpointSample

__all__ = ["ShardReader", "ViewpointSample"]
