"""Shipped detector configs (YAML): det_paper (paper values), det_demo (CPU demo), det_tiny (tests)."""
