# workcell_mesh: a feeding station for paper_arm (robots/paper_arm.urdf) with two STL mesh
# obstacles (scenes/meshes/, generated once with trimesh): a thin-walled hopper (funnel) and an
# L angle bracket riding on a conveyor. World frame = the arm's root link (shoulder at the
# origin, floor at z = -0.80). Meshes are surfaces for the collision checker. See scenes/README.md.
obstacles:
  - name: conveyor                   # belt top at z = -0.40, running along y
    box: {size: [0.30, 1.30, 0.40]}
    pose: {xyz: [0.80, 0.0, -0.60]}
  - name: bracket                    # an L bracket (0.30 x 0.20 x 0.25 m, 2 cm plates) on the belt
    mesh: {file: meshes/bracket.stl}
    pose: {xyz: [0.68, -0.42, -0.40], rpy: [0, 0, 0.35]}
  - name: hopper                     # funnel, spout end at z = -0.30, rim r = 0.17 at z = 0.0
    mesh: {file: meshes/hopper.stl}
    pose: {xyz: [0.50, 0.42, -0.30]}
  - name: hopper_leg_1
    cylinder: {radius: 0.02, length: 0.62}
    pose: {xyz: [0.50, 0.62, -0.49]}
  - name: hopper_leg_2
    cylinder: {radius: 0.02, length: 0.62}
    pose: {xyz: [0.30, 0.42, -0.49]}
  - name: hopper_strut_1             # from each leg to the funnel's wall
    box: {size: [0.02, 0.10, 0.02]}
    pose: {xyz: [0.50, 0.565, -0.19]}
  - name: hopper_strut_2
    box: {size: [0.10, 0.02, 0.02]}
    pose: {xyz: [0.355, 0.42, -0.19]}
  - name: fence                      # safety fence behind the arm
    box: {size: [0.04, 2.0, 2.0]}
    pose: {xyz: [-0.50, 0.0, 0.20]}
  - name: control_cabinet
    box: {size: [0.40, 0.30, 0.90]}
    pose: {xyz: [0.05, -0.75, -0.35]}
queries:
  - name: hopper_to_belt
    robot: ../robots/paper_arm.urdf
    start: [0.76, 0.94, -1.78]         # tip in the hopper's mouth
    goal: [0.16, 0.43, -1.71]          # tip over the belt, in front of the bracket
  - name: past_the_bracket
    robot: ../robots/paper_arm.urdf
    start: [-0.15, 0.34, -1.18]        # tip over the belt
    goal: [-0.73, -0.01, -0.37]        # tip beyond the bracket, at the belt's far end
  - name: belt_end_to_hopper
    robot: ../robots/paper_arm.urdf
    start: [-0.73, -0.01, -0.37]
    goal: [0.76, 0.94, -1.78]
