# Table in front of the robot (+x) with two boxes on it. Top face at z = 0.40 m.
obstacles:
  - name: floor
    box: {size: [4.0, 4.0, 0.1]}
    pose: {xyz: [0.0, 0.0, -0.05]}
  - name: table
    box: {size: [0.8, 1.4, 0.04]}
    pose: {xyz: [0.95, 0.0, 0.38]}
  - name: box_tall
    box: {size: [0.25, 0.25, 0.45]}
    pose: {xyz: [0.85, 0.0, 0.625]}
  - name: box_low
    box: {size: [0.3, 0.2, 0.2]}
    pose: {xyz: [0.9, 0.45, 0.5], rpy: [0.0, 0.0, 0.3]}
  - name: post
    cylinder: {radius: 0.05, length: 0.6}
    pose: {xyz: [0.75, -0.45, 0.7]}
