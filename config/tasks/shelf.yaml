# Open shelf: tool moves between the compartments and the front (evaluation set).
scene: ../scenes/shelf.yaml
tasks:
  - name: low_to_high
    start: [-0.5, 0.28, 1.78, -0.92, -1.01, -0.24]
    goal: [0.41, 0.28, 0.97, -0.58, 1.07, -0.53]
  - name: mid_board
    start: [-0.03, 0.5, 1.26, 0.5, 0.83, -0.18]
    goal: [-0.18, -0.01, 1.12, -0.07, 0.97, 1.29]
  - name: low_to_upper_front
    start: [-0.23, 0.26, 1.52, -1.41, 0.19, 0.49]
    goal: [0.15, 0.61, 0.47, 0.37, 1.13, 0.85]
