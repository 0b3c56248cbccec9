# yaml-language-server: $schema=../gcf_mesh/schemas/scenario.schema.json
# Paper Table 1: six robots by GCF in a spiral formation (Fig. 14 shows ten: fig14_spiral_gcf.yaml).
name: fig14-spiral-gcf6
description: Six robots, one group, Archimedean spiral formation; the leader drives straight.
seed: 14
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
  - {id: 2, pose: [-2.0, 1.0, 0.0]}
  - {id: 3, pose: [-3.0, -2.0, 0.3]}
  - {id: 4, pose: [-1.0, 3.0, -0.2]}
  - {id: 5, pose: [-5.0, 0.0, 0.1]}
  - {id: 6, pose: [-4.0, 4.0, -0.5]}
groups:
  - name: all
    leader: 1
    members: [1, 2, 3, 4, 5, 6]
    formation: {shape: spiral, spacing: 1.0, assign: optimal}
leader:
  path: {type: line, v: 1.0}
controller:
  law: gcf
  gains: {k_x: 1.5, k_y: 2.0, k_theta: 0.5, k_a: 0.5, k_b: 0.5}
  max_age: 0.5      # s, neighbour states older than this are not used
