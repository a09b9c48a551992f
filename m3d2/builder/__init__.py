"""``m3d2 build``: Matterport3D^2 shards (oriented boxes, centre visibility, Parquet tables, MCAP) from raw scans."""
