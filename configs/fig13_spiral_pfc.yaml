# yaml-language-server: $schema=../gcf_mesh/schemas/scenario.schema.json
# Paper Fig. 13 / Table 1: nine robots by PFC (its reference [2]) in a spiral formation,
# on the same unicycles, limits and tolerance as the GCF cases (fig14_spiral_gcf*.yaml).
name: fig13-spiral-pfc
description: Nine robots, PFC ring about a fixed target, Archimedean spiral radii.
seed: 13
time:
  dt: 0.05          # s, control period (20 Hz), also the RK4 step
  duration: 60.0    # s
convergence:
  tolerance: 0.1    # m, sqrt((r - R)^2 + (R dalpha)^2) of every robot
d: 0.01             # m, axle offset (Sec. 4.1)
robot_defaults:
  v_max: 2.0        # m/s, as GCF's followers
  omega_max: 2.0    # rad/s
robots:
  - {id: 1, pose: [6.0, 1.0, 0.0]}
  - {id: 2, pose: [3.0, 5.0, 1.0]}
  - {id: 3, pose: [-2.0, 6.0, 2.0]}
  - {id: 4, pose: [-6.0, 3.0, 3.0]}
  - {id: 5, pose: [-7.0, -2.0, -2.5]}
  - {id: 6, pose: [-3.0, -6.0, -1.5]}
  - {id: 7, pose: [1.0, -7.0, -1.0]}
  - {id: 8, pose: [5.0, -5.0, 0.5]}
  - {id: 9, pose: [8.0, -2.0, 1.5]}
pfc:
  target: [0.0, 0.0]
  target_velocity: [0.0, 0.0]
  k_r: 1.0          # the reference's gains (Sec. 4: k_r = k_theta = 1)
  k_theta: 1.0
  spiral: {r0: 1.5, growth: 0.5}   # R_i = 1.5 + 0.5 * 2 pi i / 9 m
