"""Benchmark of Adaptive AA* against breadth-first search, unit-matrix A* and OMPL planners (``aastar bench``)."""
