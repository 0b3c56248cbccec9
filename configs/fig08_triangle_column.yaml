# yaml-language-server: $schema=../gcf_mesh/schemas/scenario.schema.json
# Paper Fig. 8: one leader on a circle, four followers forming a triangle and a column at once,
# over the communication topology of Eq. 16 (robot 5 has the largest out-degree: the leader).
name: fig08-triangle-column
description: Leader at the origin heading 0 on a circle; followers start at (-3,-3), (2,4), (8,-4), (-4,2).
seed: 8
time:
  dt: 0.05          # s, control period (20 Hz)
  physics_dt: 0.05  # s, RK4 step of the kinematics (error < 1e-7 m per step here)
  duration: 30.0    # s
convergence:
  tolerance: 0.1    # m, |e_f| of every follower (Eq. 32)
d: 0.01             # m, axle offset (Sec. 4.1)
robot_defaults:
  v_max: 2.0        # m/s, followers (the paper limits only the leader)
  omega_max: 2.0    # rad/s
robots:
  - {id: 1, pose: [-3.0, -3.0, 0.0]}
  - {id: 2, pose: [2.0, 4.0, 0.0]}
  - {id: 3, pose: [8.0, -4.0, 0.0]}
  - {id: 4, pose: [-4.0, 2.0, 0.0]}
  - {id: 5, pose: [0.0, 0.0, 0.0], v_max: 1.0, omega_max: 0.2}   # Sec. 4.1 leader limits
groups:
  - name: all
    leader: 5
    members: [1, 2, 3, 4, 5]
    formation:
      parts:
        - {shape: triangle, members: [3, 4], spacing: 1.5}           # 5, 3, 4: the triangle
        - {shape: column, members: [2, 1], spacing: 1.5, offset: [-1.3, 0.0]}  # 2, 1 trail it
topology:
  mode: explicit
  adjacency:        # Eq. 16, row i lists whom robot i hears
    - [0, 1, 1, 1, 1]
    - [0, 0, 0, 0, 1]
    - [0, 0, 0, 1, 1]
    - [0, 0, 1, 0, 1]
    - [0, 0, 0, 0, 0]
leader:
  path: {type: circle, v: 1.0, omega: 0.2}   # radius 5 m at the leader's limits
controller:
  law: gcf
  gains: {k_x: 1.5, k_y: 2.0, k_theta: 0.5, k_a: 0.5, k_b: 0.5}
  max_age: 0.5      # s, neighbour states older than this are not used
