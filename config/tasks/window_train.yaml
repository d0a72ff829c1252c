# Wall with a window: training tasks (not used for evaluation).
scene: ../scenes/window.yaml
tasks:
  - name: train_a
    start: [0.78, -1.31, 2.13, 0.13, 1.54, -0.07]
    goal: [0.07, -0.0, 1.43, 1.2, 0.04, 0.21]
  - name: train_b
    start: [1.0, -0.47, 1.37, -1.37, 1.59, 0.11]
    goal: [0.07, 0.42, 0.87, -0.63, 1.35, 1.31]
  - name: train_c
    start: [-1.02, -0.43, 2.15, 1.25, -1.02, -1.26]
    goal: [0.08, 0.32, 1.09, 1.42, -1.48, -1.23]
