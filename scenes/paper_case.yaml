# paper_case: the paper_arm (robots/paper_arm.urdf) at a work table.
# World frame = the arm's root link: origin where the waist and shoulder axes meet,
# z up, the floor at z = -0.80. See scenes/README.md for the sketch.
obstacles:
  - name: table_top                  # 0.80 x 1.20 m top, surface at z = -0.35
    box: {size: [0.80, 1.20, 0.04]}
    pose: {xyz: [0.72, 0.0, -0.37]}
  - name: table_leg_1
    box: {size: [0.05, 0.05, 0.41]}
    pose: {xyz: [0.36, -0.56, -0.595]}
  - name: table_leg_2
    box: {size: [0.05, 0.05, 0.41]}
    pose: {xyz: [1.08, -0.56, -0.595]}
  - name: table_leg_3
    box: {size: [0.05, 0.05, 0.41]}
    pose: {xyz: [0.36, 0.56, -0.595]}
  - name: table_leg_4
    box: {size: [0.05, 0.05, 0.41]}
    pose: {xyz: [1.08, 0.56, -0.595]}
  - name: pillar                     # floor-to-ceiling column beside the arm
    cylinder: {radius: 0.08, length: 2.2}
    pose: {xyz: [-0.15, 0.62, 0.30]}
  - name: shelf_board                # overhead board, underside at z = 0.50
    box: {size: [0.70, 0.90, 0.03]}
    pose: {xyz: [0.55, -0.15, 0.515]}
  - name: shelf_hanger               # hangs the board from the ceiling
    box: {size: [0.04, 0.04, 0.60]}
    pose: {xyz: [0.22, 0.28, 0.83]}
  - name: crate                      # boxes on the table
    box: {size: [0.22, 0.30, 0.24]}
    pose: {xyz: [0.62, -0.05, -0.23]}
  - name: carton
    box: {size: [0.16, 0.16, 0.30]}
    pose: {xyz: [0.85, 0.40, -0.20], rpy: [0, 0, 0.4]}
  - name: small_box
    box: {size: [0.12, 0.18, 0.10]}
    pose: {xyz: [0.90, -0.42, -0.30], rpy: [0, 0, -0.3]}
queries:
  - name: crate_left_to_right        # forearm down at table height, past the crate
    robot: ../robots/paper_arm.urdf
    start: [-0.63, 0.70, -1.73]
    goal: [0.51, 0.66, -1.91]
  - name: around_the_pillar          # swing the stretched arm past the pillar
    robot: ../robots/paper_arm.urdf
    start: [1.14, 0.61, -1.23]
    goal: [2.51, 1.11, -1.80]
  - name: over_the_shelf_to_under    # from above the shelf board to between board and table
    robot: ../robots/paper_arm.urdf
    start: [-0.11, 1.60, -0.80]
    goal: [0.11, 0.75, -0.82]
