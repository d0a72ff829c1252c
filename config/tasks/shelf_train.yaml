# Open shelf: training tasks (not used for evaluation; two are evaluation tasks reversed).
scene: ../scenes/shelf.yaml
tasks:
  - name: train_a
    start: [0.41, 0.28, 0.97, -0.58, 1.07, -0.53]
    goal: [-0.5, 0.28, 1.78, -0.92, -1.01, -0.24]
  - name: train_b
    start: [-0.18, -0.01, 1.12, -0.07, 0.97, 1.29]
    goal: [-0.03, 0.5, 1.26, 0.5, 0.83, -0.18]
  - name: train_c
    start: [0.14, 0.06, 1.82, 0.92, -0.74, -1.09]
    goal: [-0.38, 0.5, 0.9, -0.58, -1.46, -1.33]
