"""The paper's 3D experiment: an L-shaped object through a bottleneck (Table 1, Fig. 3, Fig. 4)."""
