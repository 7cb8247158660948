# shelf: a bookshelf in front of arm6 (robots/arm6.urdf, allowed pairs robots/arm6.srdf).
# The arm stands at the origin (floor at z = 0, shoulder at z = 0.70) and faces +x; the shelf's
# open front is at x = 0.62, its compartments are 0.30 m deep. See scenes/README.md.
obstacles:
  - name: floor                      # top at z = -0.06: 6 cm under the base plate (clearance rule)
    box: {size: [3.0, 3.0, 0.05]}
    pose: {xyz: [0.3, 0.0, -0.085]}
  - name: side_left                  # y = +0.61 .. +0.63
    box: {size: [0.32, 0.02, 1.52]}
    pose: {xyz: [0.78, 0.62, 0.70]}
  - name: side_right                 # y = -0.53 .. -0.51
    box: {size: [0.32, 0.02, 1.52]}
    pose: {xyz: [0.78, -0.52, 0.70]}
  - name: back_panel
    box: {size: [0.02, 1.16, 1.52]}
    pose: {xyz: [0.95, 0.05, 0.70]}
  - name: plinth                     # floor to z = 0.10
    box: {size: [0.32, 1.12, 0.16]}
    pose: {xyz: [0.78, 0.05, 0.02]}
  - name: board_low                  # top surface z = 0.40
    box: {size: [0.32, 1.12, 0.025]}
    pose: {xyz: [0.78, 0.05, 0.3875]}
  - name: board_middle               # top surface z = 0.76
    box: {size: [0.32, 1.12, 0.025]}
    pose: {xyz: [0.78, 0.05, 0.7475]}
  - name: board_high                 # top surface z = 1.12
    box: {size: [0.32, 1.12, 0.025]}
    pose: {xyz: [0.78, 0.05, 1.1075]}
  - name: top_board
    box: {size: [0.32, 1.16, 0.025]}
    pose: {xyz: [0.78, 0.05, 1.4725]}
  - name: divider                    # splits the lower compartment at y = 0.05
    box: {size: [0.30, 0.02, 0.335]}
    pose: {xyz: [0.79, 0.05, 0.5775]}
  - name: books_low                  # a row of books standing on board_low
    box: {size: [0.22, 0.30, 0.24]}
    pose: {xyz: [0.82, -0.30, 0.52]}
  - name: book_leaning
    box: {size: [0.20, 0.04, 0.26]}
    pose: {xyz: [0.83, 0.45, 0.52], rpy: [0.35, 0, 0]}
  - name: box_high                   # a storage box on board_high
    box: {size: [0.24, 0.28, 0.18]}
    pose: {xyz: [0.81, 0.35, 1.21]}
  - name: vase_high
    cylinder: {radius: 0.06, length: 0.22}
    pose: {xyz: [0.80, -0.30, 1.23]}
queries:
  # wrist locked straight (joint_4 = joint_5 = joint_6 = 0): the shoulder and elbow carry the gripper
  - name: wrist_locked_lower_left_to_upper
    robot: ../robots/arm6.urdf
    joints: [joint_1, joint_2, joint_3]
    fixed: {joint_4: 0.0, joint_5: 0.0, joint_6: 0.0}
    start: [0.10, -0.79, 1.18]        # gripper in the lower compartment, left of the divider
    goal: [-0.48, 0.83, -1.10]        # gripper in the upper compartment
  - name: wrist_locked_upper_to_top
    robot: ../robots/arm6.urdf
    joints: [joint_1, joint_2, joint_3]
    fixed: {joint_4: 0.0, joint_5: 0.0, joint_6: 0.0}
    start: [-0.48, 0.83, -1.10]
    goal: [-0.21, 0.91, -0.41]        # gripper in the top compartment, between box and vase
  - name: wrist_locked_top_to_lower_left
    robot: ../robots/arm6.urdf
    joints: [joint_1, joint_2, joint_3]
    fixed: {joint_4: 0.0, joint_5: 0.0, joint_6: 0.0}
    start: [-0.21, 0.91, -0.41]
    goal: [0.10, -0.79, 1.18]
  # all six joints
  - name: lower_left_to_upper_rolled
    robot: ../robots/arm6.urdf
    start: [0.10, -0.79, 1.18, 0.0, 0.0, 0.0]
    goal: [-0.48, 0.83, -1.10, 1.57, 0.0, 0.0]
  - name: upper_to_top_rolled
    robot: ../robots/arm6.urdf
    start: [-0.48, 0.83, -1.10, 0.0, 0.0, 1.57]
    goal: [-0.31, 0.93, -0.40, -0.62, 0.0, 0.15]
  - name: bottom_to_upper
    robot: ../robots/arm6.urdf
    start: [-0.22, -1.07, 0.86, 2.77, 0.0, 1.78]
    goal: [-0.38, 0.98, -1.27, 0.35, 0.0, 0.77]
