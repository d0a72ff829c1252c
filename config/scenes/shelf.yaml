# Open shelf in front of the robot (+x): two sides, a back panel and three boards, i.e. two compartments
# (0.42 ... 0.82 m and 0.86 ... 1.26 m high) opening towards the robot.
obstacles:
  - name: floor
    box: {size: [4.0, 4.0, 0.1]}
    pose: {xyz: [0.0, 0.0, -0.05]}
  - name: side_left
    box: {size: [0.5, 0.04, 1.3]}
    pose: {xyz: [1.0, 0.5, 0.65]}
  - name: side_right
    box: {size: [0.5, 0.04, 1.3]}
    pose: {xyz: [1.0, -0.5, 0.65]}
  - name: back
    box: {size: [0.04, 1.04, 1.3]}
    pose: {xyz: [1.27, 0.0, 0.65]}
  - name: board_low
    box: {size: [0.5, 0.96, 0.04]}
    pose: {xyz: [1.0, 0.0, 0.40]}
  - name: board_mid
    box: {size: [0.5, 0.96, 0.04]}
    pose: {xyz: [1.0, 0.0, 0.84]}
  - name: board_top
    box: {size: [0.5, 0.96, 0.04]}
    pose: {xyz: [1.0, 0.0, 1.28]}
