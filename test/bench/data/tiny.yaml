# Two short manutec r2 tasks in the table scene, sized for the benchmark's tests.
scene: ../../../config/scenes/table.yaml
tasks:
  - name: swing_left
    start: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    goal: [1.2, 0.3, -0.4, 0.0, 0.5, 0.0]
  - name: swing_right
    start: [0.4, -0.2, 0.3, 0.0, -0.3, 0.0]
    goal: [-1.0, 0.2, 0.6, 0.3, 0.4, 0.2]
