# Table with boxes: training tasks (not used for evaluation).
scene: ../scenes/table.yaml
tasks:
  - name: train_a
    start: [-0.51, -0.02, 1.64, 0.33, 1.34, -0.32]
    goal: [0.3, 0.04, 1.76, 0.73, -0.28, -1.03]
  - name: train_b
    start: [-0.39, -0.48, 2.2, 0.51, -0.16, 0.69]
    goal: [0.09, -0.5, 2.27, -0.58, -0.72, 0.76]
  - name: train_c
    start: [-0.32, 0.86, 0.95, -1.07, -1.83, 0.0]
    goal: [0.58, 0.34, 1.34, -1.47, 1.55, -0.49]
  - name: train_d
    start: [-0.35, -0.13, 1.79, -0.2, 0.16, -0.22]
    goal: [0.52, -0.6, 2.21, -1.15, 0.68, -0.98]
  - name: train_e
    start: [-0.3, 0.2, 1.56, 1.49, 0.59, -1.13]
    goal: [0.37, -0.55, 2.05, 0.33, 0.64, -1.43]
