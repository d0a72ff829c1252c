# Wall with a window: the forearm must go through the window to reach behind the wall (evaluation set).
scene: ../scenes/window.yaml
tasks:
  - name: through_from_left
    start: [-0.44, 1.16, -1.13, -0.14, -1.41, -0.29]
    goal: [0.05, 0.29, 1.23, 1.39, -1.06, 1.43]
  - name: through_from_front
    start: [-0.62, -0.81, 1.8, -1.22, 0.38, 0.69]
    goal: [-0.09, 0.58, 0.47, 0.97, 1.88, 0.39]
  - name: through_from_right
    start: [-1.24, -0.71, 1.6, 1.01, -0.58, 1.04]
    goal: [0.13, 0.25, 1.27, 1.43, -0.7, 1.35]
