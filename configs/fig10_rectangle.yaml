# yaml-language-server: $schema=../gcf_mesh/schemas/scenario.schema.json
# Paper Fig. 10: six robots form a rectangle while the leader drives to a goal point (Eq. 14).
name: fig10-rectangle
description: Six robots, one group, rectangle (2 x 3) formation; the leader goes to (25, 10).
seed: 10
time:
  dt: 0.05          # s, control period (20 Hz)
  physics_dt: 0.05  # s, RK4 step of the kinematics
  duration: 40.0    # s
convergence:
  tolerance: 0.1    # m, |e_f| of every follower (Eq. 32)
d: 0.01             # m, axle offset (Sec. 4.1)
robot_defaults:
  v_max: 2.0        # m/s, followers (the paper limits only the leader)
  omega_max: 2.0    # rad/s
robots:
  - {id: 1, pose: [0.0, 0.0, 0.0], v_max: 1.0, omega_max: 0.2}   # leader, Sec. 4.1 limits
  - {id: 2, pose: [-3.0, 2.0, 0.0]}
  - {id: 3, pose: [-4.0, -3.0, 0.8]}
  - {id: 4, pose: [1.0, -3.5, 1.5]}
  - {id: 5, pose: [-6.0, 0.5, -0.4]}
  - {id: 6, pose: [2.0, 3.0, -0.7]}
groups:
  - name: all
    leader: 1
    members: [1, 2, 3, 4, 5, 6]
    formation: {shape: rectangle, spacing: 1.5, assign: optimal}
leader:
  # Eq. 14: speed m + k D, D the distance to the goal, saturated at the leader's limits.
  path: {type: goal, point: [25.0, 10.0], m: 0.3, k: 0.1, k_heading: 1.0, tolerance: 0.2}
controller:
  law: gcf
  gains: {k_x: 1.5, k_y: 2.0, k_theta: 0.5, k_a: 0.5, k_b: 0.5}
  max_age: 0.5      # s, neighbour states older than this are not used
