# Parameters of the aastar_planner node (the defaults; a test keeps them equal to the node's declarations).
# Use: aastar_planner --ros-args --params-file config/aastar_planner.yaml
aastar_planner:
  ros__parameters:
    robot_description: ""         # the URDF as text (launch files pass it); empty = the robot_description topic
    robot_description_semantic: ""  # the SRDF as text; empty = the robot_description_semantic topic
    robot_description_timeout: 0.5  # s, wait for a publisher of those topics (0 = do not look)
    urdf_file: ""                 # neither of the above: this file; empty = bundled urdf/manutec_r2.urdf
    srdf_file: ""                 # empty = the SRDF next to the URDF (or the bundled one); "none" = no SRDF
    scene_file: "table.yaml"      # bare names are looked up in config/scenes/
    joint_limits_file: ""         # empty = config/joint_limits.yaml (velocity, acceleration)
    matrix_file: ""               # empty = $ROS_HOME/aastar_ros/<robot>_matrix.json ($ROS_HOME: ~/.ros)
    frame_id: "base_link"           # the robot's root frame: trajectories, markers, pose goals
    joint_state_max_age: 1.0      # s, oldest joint state a request without a start plans from
    joint_state_wait: 1.0         # s, longest wait of such a request for a young enough one (0 = none)
    tool_frame: ""                # pose goals and ~/planned_path; empty = the URDF's last link
    ik:
      position_tolerance: 0.001   # m, default of pose goals
      orientation_tolerance: 0.01 # rad, default of pose goals
      random_seeds: 24
      max_solutions: 8            # distinct IK solutions searched for at once
      distinct: 0.1               # rad, closer solutions count as one
      timeout: 1.0                # s, within the request's budget
    max_concurrent_goals: 2       # action goals planned at once; more are rejected (the log says why)
    feedback_rate: 5.0            # Hz, action feedback while planning
    markers:
      robot_poses: 4              # robot poses drawn along each plan on ~/planned_path
    resolution: 0.3               # rad, step of the initial unit matrix rows
    motion_check_step: 0.05       # rad, collision checks along a motion
    margin: 0.011                 # m, safety distance to obstacles (> half the 2 cm sample displacement)
    epsilon: 6.0                  # heuristic inflation of the first solution
    final_epsilon: 1.0            # anytime target
    anytime: false
    timeout: 10.0                 # s, default planning budget (request timeout 0)
    max_timeout: 60.0             # s, largest budget a request may ask for
    max_expansions: 0             # 0 = unlimited
    guide: true                   # workspace guide (tool-point route around obstacles) in passes with epsilon > 1
    guide_after: 200              # expansions before the guide is consulted
    guide_turns: 2                # guided-list pops per pop from the admissible anchor list
    guide_lever: 0.2              # m of tool route the guide weighs like 1 rad of joint motion
    goal_connect_steps: 0.0       # goal region in steps per joint; 0 = every expanded point tries the goal
    bidirectional: true           # a search from the goal takes turns with the forward one; the first path answers
    bidirectional_slice: 100      # expansions per turn
    bidirectional_after: 0        # expansions of the forward search alone before the search from the goal starts
    shortcut: true                # straighten the found path between its own points (checked) before timing it
    experience_url: ""            # postgresql://user@host/db: the roadmap on PostgreSQL (docs/fleet.md); "" = SQLite
    experience:
      db_timeout: 0.0             # s a plan waits for the fleet store's commit; 0 = spooled, written behind the answer
      poll_interval: 0.2          # s between two looks at the fleet store for the other nodes' paths and steps
      spool: ""                   # queued paths kept across restarts; empty = beside the matrix file
    roadmap:
      enabled: true               # answer from the roadmap of solved paths (in turns with the search); add every answer
      file: ""                    # empty = beside the matrix file: <robot>_roadmap.sqlite
      max_nodes: 5000             # size cap; the least used nodes are evicted above it
      merge_radius: 0.05          # rad, points closer than this (largest joint difference) to a node become that node
    learning:
      enabled: true
      increment: 2.0              # the rule the benchmark chose: +2 on every used row, weights capped at 10
      top_k: 0                    # 0 = every used row
      min_share: 0.0
      max_weight: 10.0            # 0 = no limit
    velocity_scaling: 0.5
    acceleration_scaling: 0.5
    trajectory:
      max_deviation: 0.011        # m, farthest a robot point of a blended corner strays from the checked path; 0 = stop
      verify_step: 0.0125         # rad, checks along the interpolated trajectory (and <= 2 cm robot travel between)
      limit_tolerance: 0.01       # relative velocity/acceleration excess the check accepts (rounding only)
      blend_retries: 1            # smaller blends (a quarter of the deviation) at a corner whose blend fails the check
      stop_at_corners: true       # then stop at that corner; false = refuse the trajectory
      clearance_blends: true      # widen blends as far as a distance query at the corner proves clear
      skip_far_checks: true       # leave out checks a distance query proves (same verdict)
      smooth_rounds: 0            # rounds of corner cutting before the timing (docs/trajectory.md); 0 = none
      time_shortcuts: 0           # random shortcuts in motion time before the corner cutting (docs/trajectory.md); 0 = none
      max_jerk: 0.0               # rad/s^3 per joint, 0 = none; > 0: jerk-limited, stopping at every corner
    moveit:
      enabled: true               # serve move_group's interfaces (docs/moveit.md); false beside MoveIt's own move_group
      planner_id: AAStar          # the planner_id MoveIt requests may name (empty ones too)
    controller_action: /joint_trajectory_controller/follow_joint_trajectory   # FollowJointTrajectory that executes
    trajectory_execution:
      allowed_start_tolerance: 0.01                 # rad, robot vs the trajectory's first point; 0 = unchecked
      allowed_execution_duration_scaling: 1.2       # execution may take this times the duration ...
      allowed_goal_duration_margin: 0.5             # ... plus this [s], then it is canceled (TIMED_OUT)
