# Free cell: only the floor. The floor's top face is the mounting plane z = 0 of base_link.
obstacles:
  - name: floor
    box: {size: [4.0, 4.0, 0.1]}
    pose: {xyz: [0.0, 0.0, -0.05]}
