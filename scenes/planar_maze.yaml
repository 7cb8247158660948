# planar_maze: walls around the planar arms (robots/planar_2r.urdf, robots/planar_3r.urdf).
# Both arms stand at the origin with their links in the plane z = 0.27 .. 0.33; every wall
# is 0.60 m tall (z 0 .. 0.60) so it cuts that plane. See scenes/README.md for the sketch.
# Every obstacle is at least 0.60 m from the arms' axis, so planar_2r's elbow (0.535 m out)
# keeps 7 cm from all of them; the passages between the walls are 0.23 .. 0.36 m wide.
obstacles:
  - name: wall_east                  # x = 0.64 .. 0.68, y = -0.30 .. 0.20
    box: {size: [0.04, 0.50, 0.60]}
    pose: {xyz: [0.66, -0.05, 0.30]}
  - name: post_northeast             # leaves a 25 cm passage above wall_east
    cylinder: {radius: 0.05, length: 0.60}
    pose: {xyz: [0.62, 0.50, 0.30]}
  - name: wall_north                 # y = 0.66 .. 0.70, x = -0.45 .. 0.25
    box: {size: [0.70, 0.04, 0.60]}
    pose: {xyz: [-0.10, 0.68, 0.30]}
  - name: wall_northwest             # a diagonal wall across the north-west corner
    box: {size: [0.44, 0.04, 0.60]}
    pose: {xyz: [-0.70, 0.47, 0.30], rpy: [0, 0, -0.9]}
  - name: post_west
    cylinder: {radius: 0.06, length: 0.60}
    pose: {xyz: [-0.68, -0.10, 0.30]}
  - name: wall_south                 # y = -0.72 .. -0.68, x = -0.25 .. 0.35
    box: {size: [0.60, 0.04, 0.60]}
    pose: {xyz: [0.05, -0.70, 0.30]}
  - name: wall_southeast             # a stub off wall_south, pointing at the arm (y up to -0.52)
    box: {size: [0.04, 0.16, 0.60]}
    pose: {xyz: [0.33, -0.60, 0.30]}
  - name: block_southwest
    box: {size: [0.16, 0.16, 0.60]}
    pose: {xyz: [-0.58, -0.58, 0.30], rpy: [0, 0, 0.5]}
queries:
  # planar_2r (joint_1, joint_2)
  - name: 2r_northeast_gap_to_northwest_corner
    robot: ../robots/planar_2r.urdf
    start: [0.71, 0.80]                # tip in the gap between wall_north and post_northeast
    goal: [2.22, 0.37]                 # tip in the corner of wall_north and wall_northwest
  - name: 2r_elbow_flip_under_wall_north
    robot: ../robots/planar_2r.urdf
    start: [1.63, -2.61]
    goal: [1.24, 2.17]
  - name: 2r_south_to_west
    robot: ../robots/planar_2r.urdf
    start: [-1.93, 2.46]
    goal: [-2.36, -2.17]
  # planar_3r (joint_1, joint_2, joint_3)
  - name: 3r_through_northeast_gap
    robot: ../robots/planar_3r.urdf
    start: [1.98, -1.81, -1.12]
    goal: [0.95, 0.06, -1.06]          # tip beyond the gap, at (0.75, 0.65)
  - name: 3r_south_pocket_to_west_post
    robot: ../robots/planar_3r.urdf
    start: [-2.73, 1.61, 1.49]
    goal: [-1.46, -1.77, -0.34]
  - name: 3r_north_to_centre
    robot: ../robots/planar_3r.urdf
    start: [0.93, 1.86, 0.38]
    goal: [2.14, -2.41, -0.59]
