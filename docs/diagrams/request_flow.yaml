# One ~/plan request, from the service call to the published trajectory (docs/architecture.md).
# Rendered to request_flow.svg by scripts/draw_diagrams.py; a test keeps the SVG equal to this source.
# The numbers of the edges are the steps of "One request, step by step" in docs/architecture.md.
title: "One ~/plan request: from the service call to the published trajectory"
grid: {column_width: 262, row_height: 100, box_width: 224, box_height: 54}
bands:
  - {label: "clients", rows: [0, 0]}
  - {label: "node\nrank 3", rows: [1, 2]}
  - {label: "robot\nrank 2", rows: [3, 3]}
  - {label: "core\nrank 0", rows: [4, 4]}
boxes:
  client: {label: "PlanPath client\nnode/client.py: connect, call", column: 0, row: 0, style: external}
  subscriber: {label: "~/trajectory subscriber\ne.g. a trajectory controller", column: 2, row: 0, style: external}
  plan: {label: "~/plan: PlannerNode._on_plan\nconversions: JointState -> q", column: 0, row: 1}
  store: {label: "MatrixStore.update\nnode/matrix_store.py: flock", column: 4, row: 1}
  timing: {label: "time_parameterize\ntrajectory.py: toppra, check", column: 1, row: 2}
  message: {label: "conversions.trajectory_msg\nq(t) -> JointTrajectory", column: 2, row: 2}
  planner: {label: "JointSpacePlanner.plan\nrobot/planner.py", column: 0, row: 3}
  checker: {label: "CollisionChecker\nchecker.py: Pinocchio + Coal", column: 2, row: 3}
  guide: {label: "workspace guide\nguide.py: voxel wavefront", column: 3, row: 3}
  shortcut: {label: "shortcut\ncore/shortcut.py", column: 0, row: 4}
  fallback: {label: "portfolio_run: PlanRun(s)\ncore/learning.py, run.py", column: 1, row: 4}
  search: {label: "Search: A* / ARA*, both ways\ncore/search.py, lattice.py", column: 2, row: 4}
  learning: {label: "LearnedMatrix.update\nsave_matrix: persistence.py", column: 4, row: 4}
edges:
  - {from: client, to: plan, label: "1 PlanPath.Request"}
  - {from: plan, to: planner, label: "2 start, goal [rad]", at: 0.3}
  - {from: planner, to: fallback, label: "3 matrix, callables", at: 0.45}
  - {from: fallback, to: search, label: "4 search", dy: 34}
  - {from: search, to: checker, label: "5 is_state_valid, is_motion_valid", dashed: true}
  - {from: search, to: guide, label: "6 guide(q)", dashed: true, at: 0.7}
  - {from: planner, to: shortcut, label: "7 shortcut(path)"}
  - {from: plan, to: timing, label: "8 final_path", at: 0.45}
  - {from: timing, to: message, label: "9 times, q, dq", dy: 34}
  - {from: plan, to: store, label: "10 learn: PlanResult", at: 0.7}
  - {from: store, to: learning, label: "11 update, save"}
  - {from: message, to: subscriber, label: "12 publish ~/trajectory", at: 0.8}
  - {from: message, to: client, label: "13 PlanPath.Response", at: 0.7}
