# Table with boxes: tool moves from one side of the tall box to the other, close to the table top (evaluation set).
scene: ../scenes/table.yaml
tasks:
  - name: around_box_high
    start: [-0.37, 0.12, 1.77, 0.98, 0.71, 0.63]
    goal: [0.38, -0.24, 2.3, 0.61, -0.15, 1.19]
  - name: around_box_wrist
    start: [-0.04, -0.25, 2.11, 1.28, -1.28, 0.67]
    goal: [0.18, -0.48, 2.2, 0.99, 0.62, -1.37]
  - name: around_box_elbow
    start: [-0.29, 0.31, 1.53, 0.97, 0.51, 0.96]
    goal: [0.5, -0.53, 2.33, 0.01, -0.15, -0.3]
  - name: around_box_low
    start: [-0.45, -0.58, 2.2, 1.29, 0.59, 0.55]
    goal: [0.34, -0.36, 2.25, 0.22, 0.41, 1.26]
  - name: over_the_box
    start: [-0.28, 1.08, 0.21, 0.15, 1.74, 0.64]
    goal: [0.27, 0.53, 0.76, 0.29, 1.75, -0.22]
