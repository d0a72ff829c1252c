# Free cell: long joint-space moves with only the floor and self-collision in the way (evaluation set).
scene: ../scenes/free.yaml
tasks:
  - name: swing_left
    start: [-1.69, 0.56, 1.74, 1.39, -1.34, -0.05]
    goal: [-1.34, -1.98, 0.83, 0.66, 1.29, -0.65]
  - name: fold_over
    start: [1.14, -1.29, -0.59, -1.48, -0.91, -0.24]
    goal: [-1.85, -0.43, -1.53, 1.02, -0.42, 1.42]
  - name: wrist_flip
    start: [1.47, -0.23, -1.66, 1.22, -1.86, -0.59]
    goal: [-0.7, 0.02, -2.76, -0.02, 1.81, -0.64]
  - name: turn_back
    start: [2.54, 0.49, -2.19, -1.16, -0.13, -1.22]
    goal: [-0.82, 1.05, -2.71, -0.16, -0.49, -0.07]
  - name: reach_up
    start: [0.71, -1.0, -0.58, 1.34, 0.57, 0.25]
    goal: [2.15, 0.93, 0.58, -0.64, 1.09, -0.75]
