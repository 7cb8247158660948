# scara_bins: a pick-and-place table for the SCARA (robots/scara.urdf).
# The table top is the plane z = 0 the robot stands on (not modelled: the tool cannot
# reach below z = 0.045). Three thin-walled bins (1 cm walls, 15 cm high, open at the
# top) and two posts stand on it. See scenes/README.md for the sketch.
obstacles:
  # bin_a: 0.26 x 0.24 m, centred at (0.46, 0.24)
  - name: bin_a_floor
    box: {size: [0.26, 0.24, 0.01]}
    pose: {xyz: [0.46, 0.24, 0.005]}
  - name: bin_a_wall_px
    box: {size: [0.01, 0.24, 0.15]}
    pose: {xyz: [0.585, 0.24, 0.075]}
  - name: bin_a_wall_nx
    box: {size: [0.01, 0.24, 0.15]}
    pose: {xyz: [0.335, 0.24, 0.075]}
  - name: bin_a_wall_py
    box: {size: [0.24, 0.01, 0.15]}
    pose: {xyz: [0.46, 0.355, 0.075]}
  - name: bin_a_wall_ny
    box: {size: [0.24, 0.01, 0.15]}
    pose: {xyz: [0.46, 0.125, 0.075]}
  # bin_b: 0.26 x 0.24 m, centred at (0.42, -0.30)
  - name: bin_b_floor
    box: {size: [0.26, 0.24, 0.01]}
    pose: {xyz: [0.42, -0.3, 0.005]}
  - name: bin_b_wall_px
    box: {size: [0.01, 0.24, 0.15]}
    pose: {xyz: [0.545, -0.3, 0.075]}
  - name: bin_b_wall_nx
    box: {size: [0.01, 0.24, 0.15]}
    pose: {xyz: [0.295, -0.3, 0.075]}
  - name: bin_b_wall_py
    box: {size: [0.24, 0.01, 0.15]}
    pose: {xyz: [0.42, -0.185, 0.075]}
  - name: bin_b_wall_ny
    box: {size: [0.24, 0.01, 0.15]}
    pose: {xyz: [0.42, -0.415, 0.075]}
  # bin_c: 0.24 x 0.26 m, centred at (-0.06, 0.50)
  - name: bin_c_floor
    box: {size: [0.24, 0.26, 0.01]}
    pose: {xyz: [-0.06, 0.5, 0.005]}
  - name: bin_c_wall_px
    box: {size: [0.01, 0.26, 0.15]}
    pose: {xyz: [0.055, 0.5, 0.075]}
  - name: bin_c_wall_nx
    box: {size: [0.01, 0.26, 0.15]}
    pose: {xyz: [-0.175, 0.5, 0.075]}
  - name: bin_c_wall_py
    box: {size: [0.22, 0.01, 0.15]}
    pose: {xyz: [-0.06, 0.625, 0.075]}
  - name: bin_c_wall_ny
    box: {size: [0.22, 0.01, 0.15]}
    pose: {xyz: [-0.06, 0.375, 0.075]}
  - name: post_east                # tall enough to stop the outer arm (z 0.48 .. 0.58)
    cylinder: {radius: 0.03, length: 0.70}
    pose: {xyz: [0.64, -0.03, 0.35]}
  - name: post_north
    cylinder: {radius: 0.025, length: 0.70}
    pose: {xyz: [0.22, 0.56, 0.35]}
  - name: feeder                   # a solid parts feeder, 0.30 m tall
    box: {size: [0.14, 0.12, 0.30]}
    pose: {xyz: [-0.12, -0.50, 0.15], rpy: [0, 0, 0.3]}
queries:
  - name: bin_a_to_bin_b             # tool 8 cm above each bin's floor; the elbow flips
    robot: ../robots/scara.urdf
    start: [-0.13, 1.36, 0.18, 1.51]
    goal: [-0.02, -1.32, 0.20, 3.15]
  - name: bin_b_to_bin_c
    robot: ../robots/scara.urdf
    start: [-1.18, 1.26, 0.18, -1.67]
    goal: [1.06, 1.39, 0.20, 5.94]
  - name: bin_c_to_bin_a             # elbow on the same side all the way
    robot: ../robots/scara.urdf
    start: [2.31, -1.38, 0.19, -3.12]
    goal: [1.10, -1.34, 0.19, 4.30]
