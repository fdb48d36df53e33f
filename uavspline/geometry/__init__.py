"""Geometry: pure numerics over float64 arrays (corners, curvature bounding, B-splines,
turns, the 3D path, densification). Knows nothing of missions, files or vehicles."""
