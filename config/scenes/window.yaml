# Wall across the front of the robot (x = 0.75 m) with a 0.45 m x 0.45 m window centred at y = 0, z = 1.05 m:
# goals behind the wall are reached only with the forearm through the window (the 6D bottleneck).
obstacles:
  - name: floor
    box: {size: [4.0, 4.0, 0.1]}
    pose: {xyz: [0.0, 0.0, -0.05]}
  - name: wall_left
    box: {size: [0.1, 1.275, 2.2]}
    pose: {xyz: [0.75, 0.8625, 1.1]}
  - name: wall_right
    box: {size: [0.1, 1.275, 2.2]}
    pose: {xyz: [0.75, -0.8625, 1.1]}
  - name: wall_below
    box: {size: [0.1, 0.45, 0.825]}
    pose: {xyz: [0.75, 0.0, 0.4125]}
  - name: wall_above
    box: {size: [0.1, 0.45, 0.925]}
    pose: {xyz: [0.75, 0.0, 1.7375]}
