# Pick-and-place workcell (aastar demo --pick-place): a table in front of the robot with two open bins, A on the
# right (y = -0.4 m) and B on the left (y = +0.4 m), 0.12 m deep, and a divider between them (top at z = 0.75 m)
# that a carried part must clear. Parts stand in the middle of a bin; the tool reaches them pointing down.
obstacles:
  - name: floor
    box: {size: [4.0, 4.0, 0.1]}
    pose: {xyz: [0.0, 0.0, -0.05]}
  - name: table
    box: {size: [0.5, 1.4, 0.04]}
    pose: {xyz: [0.7, 0.0, 0.38]}
  - name: divider
    box: {size: [0.4, 0.04, 0.35]}
    pose: {xyz: [0.7, 0.0, 0.575]}
  - name: bin_a_near
    box: {size: [0.02, 0.26, 0.12]}
    pose: {xyz: [0.57, -0.4, 0.46]}
  - name: bin_a_far
    box: {size: [0.02, 0.26, 0.12]}
    pose: {xyz: [0.83, -0.4, 0.46]}
  - name: bin_a_right
    box: {size: [0.28, 0.02, 0.12]}
    pose: {xyz: [0.7, -0.54, 0.46]}
  - name: bin_a_left
    box: {size: [0.28, 0.02, 0.12]}
    pose: {xyz: [0.7, -0.26, 0.46]}
  - name: bin_b_near
    box: {size: [0.02, 0.26, 0.12]}
    pose: {xyz: [0.57, 0.4, 0.46]}
  - name: bin_b_far
    box: {size: [0.02, 0.26, 0.12]}
    pose: {xyz: [0.83, 0.4, 0.46]}
  - name: bin_b_right
    box: {size: [0.28, 0.02, 0.12]}
    pose: {xyz: [0.7, 0.26, 0.46]}
  - name: bin_b_left
    box: {size: [0.28, 0.02, 0.12]}
    pose: {xyz: [0.7, 0.54, 0.46]}
