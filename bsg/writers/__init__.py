"""Store writers: the navigator's inputs (BEV, panoramic, object and ground-truth BEV stores) written from the build
and a trained detector (``bsg extract-bev``, ``extract-pano``, ``extract-objects``, ``gt-bev``)."""
