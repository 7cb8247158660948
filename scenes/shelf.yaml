# shelf: a bookshelf in front of arm6 (robots/arm6.urdf, allowed pairs robots/arm6.srdf).
# The arm stands at the origin (floor at z = 0, shoulder at z = 0.70) and faces +x; the shelf's
# open front is at x = 0.78, its compartments are 0.38 m deep and 1.34 m wide. The lower
# (0.46 m tall, split by a divider) and upper (0.44 m) compartments are where arm6 reaches with
# its wrist locked straight; the bottom and top compartments are out of its reach. See
# scenes/README.md.
obstacles:
  - name: floor                      # top at z = -0.06: 6 cm under the base plate (clearance rule)
    box: {size: [3.0, 3.0, 0.05]}
    pose: {xyz: [0.3, 0.0, -0.085]}
  - name: side_left                  # y = +0.69 .. +0.71, z = -0.06 .. 1.60
    box: {size: [0.38, 0.02, 1.66]}
    pose: {xyz: [0.97, 0.70, 0.77]}
  - name: side_right                 # y = -0.67 .. -0.65
    box: {size: [0.38, 0.02, 1.66]}
    pose: {xyz: [0.97, -0.66, 0.77]}
  - name: back_panel                 # x = 1.16 .. 1.18
    box: {size: [0.02, 1.40, 1.66]}
    pose: {xyz: [1.17, 0.02, 0.77]}
  - name: plinth                     # floor to z = 0.10
    box: {size: [0.38, 1.34, 0.16]}
    pose: {xyz: [0.97, 0.02, 0.02]}
  - name: board_low                  # z = 0.300 .. 0.325
    box: {size: [0.38, 1.34, 0.025]}
    pose: {xyz: [0.97, 0.02, 0.3125]}
  - name: board_middle               # z = 0.785 .. 0.810
    box: {size: [0.38, 1.34, 0.025]}
    pose: {xyz: [0.97, 0.02, 0.7975]}
  - name: board_high                 # z = 1.250 .. 1.275
    box: {size: [0.38, 1.34, 0.025]}
    pose: {xyz: [0.97, 0.02, 1.2625]}
  - name: top_board                  # z = 1.575 .. 1.600
    box: {size: [0.38, 1.40, 0.025]}
    pose: {xyz: [0.97, 0.02, 1.5875]}
  - name: divider                    # splits the lower compartment at y = 0.02 (2 cm behind the front)
    box: {size: [0.36, 0.02, 0.46]}
    pose: {xyz: [0.98, 0.02, 0.555]}
  - name: books_low                  # a row of books on board_low, against side_right
    box: {size: [0.22, 0.16, 0.24]}
    pose: {xyz: [1.02, -0.56, 0.445]}
  - name: book_leaning               # resting on board_low, its top leaning against side_left
    box: {size: [0.20, 0.04, 0.26]}
    pose: {xyz: [1.04, 0.626, 0.454], rpy: [-0.35, 0, 0]}
  - name: box_high                   # a storage box in the top compartment
    box: {size: [0.24, 0.28, 0.18]}
    pose: {xyz: [1.03, 0.35, 1.365]}
  - name: vase_high
    cylinder: {radius: 0.06, length: 0.22}
    pose: {xyz: [1.02, -0.30, 1.385]}
queries:
  # wrist locked straight (joint_4 = joint_5 = joint_6 = 0): the shoulder and elbow carry the gripper
  - name: wrist_locked_lower_left_to_upper
    robot: ../robots/arm6.urdf
    joints: [joint_1, joint_2, joint_3]
    fixed: {joint_4: 0.0, joint_5: 0.0, joint_6: 0.0}
    start: [0.18, -0.35, 0.32]        # gripper in the lower compartment, left of the divider
    goal: [-0.14, 0.55, -0.35]        # gripper in the upper compartment
  - name: wrist_locked_upper_to_lower_right
    robot: ../robots/arm6.urdf
    joints: [joint_1, joint_2, joint_3]
    fixed: {joint_4: 0.0, joint_5: 0.0, joint_6: 0.0}
    start: [-0.14, 0.55, -0.35]
    goal: [-0.42, -0.20, 0.10]        # gripper in the lower compartment, right of the divider
  - name: wrist_locked_lower_right_to_lower_left
    robot: ../robots/arm6.urdf
    joints: [joint_1, joint_2, joint_3]
    fixed: {joint_4: 0.0, joint_5: 0.0, joint_6: 0.0}
    start: [-0.42, -0.20, 0.10]
    goal: [0.18, -0.35, 0.32]
  # all six joints (planned with the exact checker; the dense map supports up to 4 joints)
  - name: lower_left_to_upper_rolled
    robot: ../robots/arm6.urdf
    start: [0.18, -0.35, 0.32, 0.0, 0.0, 0.0]
    goal: [-0.14, 0.55, -0.35, 1.57, 0.0, 0.0]
  - name: upper_to_lower_right_rolled
    robot: ../robots/arm6.urdf
    start: [-0.14, 0.55, -0.35, 0.0, 0.0, 1.57]
    goal: [-0.42, -0.20, 0.10, -0.62, 0.0, 0.15]
  - name: lower_right_to_upper_pitched
    robot: ../robots/arm6.urdf
    start: [-0.42, -0.20, 0.10, 2.77, 0.40, 1.78]
    goal: [-0.14, 0.55, -0.35, 0.35, -0.40, 0.77]
