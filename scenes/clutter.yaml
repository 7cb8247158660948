# clutter: about twenty primitives of every kind and many sizes around the arm, for paper_arm
# (robots/paper_arm.urdf, shoulder at the origin) and arm6 (robots/arm6.urdf, shoulder 0.70 m up).
# Parts hang at 0.5 .. 1.0 m from the z axis, z -0.1 .. 1.1 m, on fixtures that are not modelled,
# with at least 12 cm between any two of them. See scenes/README.md.
obstacles:
  - name: box_1
    box: {size: [0.209, 0.174, 0.248]}
    pose: {xyz: [0.71, 0.248, 1.095], rpy: [-1.79, -2.13, 0.71]}
  - name: sphere_1
    sphere: {radius: 0.077}
    pose: {xyz: [-0.509, -0.116, 0.518]}
  - name: cylinder_1
    cylinder: {radius: 0.04, length: 0.299}
    pose: {xyz: [0.66, 0.696, 0.517], rpy: [-3.07, -1.93, 1.21]}
  - name: cylinder_2
    cylinder: {radius: 0.053, length: 0.262}
    pose: {xyz: [0.41, -0.439, -0.096], rpy: [-1.46, 2.39, 0.06]}
  - name: cylinder_3
    cylinder: {radius: 0.044, length: 0.224}
    pose: {xyz: [-0.521, 0.545, 0.334], rpy: [-0.71, -1.11, -2.2]}
  - name: cylinder_4
    cylinder: {radius: 0.044, length: 0.442}
    pose: {xyz: [0.66, -0.624, 1.074], rpy: [0.87, 1.11, -2.19]}
  - name: sphere_2
    sphere: {radius: 0.048}
    pose: {xyz: [-0.047, -0.719, 0.383]}
  - name: cylinder_5
    cylinder: {radius: 0.058, length: 0.562}
    pose: {xyz: [-0.563, -0.612, 0.914], rpy: [0.44, -2.23, -1.93]}
  - name: box_2
    box: {size: [0.227, 0.178, 0.164]}
    pose: {xyz: [0.912, 0.311, 0.117], rpy: [-0.78, -0.56, -1.64]}
  - name: box_3
    box: {size: [0.077, 0.134, 0.213]}
    pose: {xyz: [-0.009, 0.503, 0.873], rpy: [-3.05, 0.81, 1.84]}
  - name: box_4
    box: {size: [0.09, 0.123, 0.086]}
    pose: {xyz: [0.114, 0.748, 0.172], rpy: [-0.97, 2.82, 0.46]}
  - name: sphere_3
    sphere: {radius: 0.076}
    pose: {xyz: [0.09, -0.664, 1.042]}
  - name: box_5
    box: {size: [0.229, 0.199, 0.166]}
    pose: {xyz: [0.985, 0.096, 0.525], rpy: [-0.46, 2.38, -0.56]}
  - name: cone_1
    cone: {radius: 0.091, length: 0.293}
    pose: {xyz: [-0.873, -0.402, 0.416], rpy: [-1.56, 1.92, 1.11]}
  - name: box_6
    box: {size: [0.062, 0.132, 0.203]}
    pose: {xyz: [0.537, 0.611, 0.121], rpy: [1.98, 1.45, -2.43]}
  - name: cone_2
    cone: {radius: 0.091, length: 0.287}
    pose: {xyz: [-0.307, 0.906, 0.953], rpy: [-2.85, -2.95, -3.01]}
  - name: cylinder_6
    cylinder: {radius: 0.046, length: 0.286}
    pose: {xyz: [-0.5, -0.804, -0.068], rpy: [0.4, 2.79, -0.76]}
  - name: box_7
    box: {size: [0.07, 0.126, 0.077]}
    pose: {xyz: [0.603, -0.169, 0.689], rpy: [1.02, 2.08, -0.77]}
  - name: sphere_4
    sphere: {radius: 0.1}
    pose: {xyz: [0.641, -0.176, -0.002]}
  - name: sphere_5
    sphere: {radius: 0.101}
    pose: {xyz: [0.243, -0.751, -0.007]}
queries:
  # paper_arm (joint_1, joint_2, joint_3)
  - name: paper_arm_unfold_to_the_left
    robot: ../robots/paper_arm.urdf
    start: [1.28, 0.62, -2.11]         # folded, tip at (0.13, 0.43, -0.21)
    goal: [0.87, 0.47, -0.26]          # stretched out to (0.60, 0.71, 0.33), past box_6
  - name: paper_arm_back_low_to_front_low
    robot: ../robots/paper_arm.urdf
    start: [-1.96, 1.08, -1.92]        # tip at (-0.22, -0.53, 0.07)
    goal: [0.08, -0.09, -1.54]         # tip low in front, at (0.47, 0.04, -0.54)
  - name: paper_arm_over_the_top
    robot: ../robots/paper_arm.urdf
    start: [2.21, -0.44, 0.85]         # tip at (-0.54, 0.73, -0.01)
    goal: [-1.47, 2.78, -2.44]         # folded straight up, tip at (0, 0, 0.34)
  # arm6, wrist locked straight (joint_4 = joint_5 = joint_6 = 0)
  - name: arm6_back_to_left
    robot: ../robots/arm6.urdf
    joints: [joint_1, joint_2, joint_3]
    fixed: {joint_4: 0.0, joint_5: 0.0, joint_6: 0.0}
    start: [-2.90, -0.58, 1.81]
    goal: [1.05, -0.29, 0.52]
  - name: arm6_low_back_to_high_left
    robot: ../robots/arm6.urdf
    joints: [joint_1, joint_2, joint_3]
    fixed: {joint_4: 0.0, joint_5: 0.0, joint_6: 0.0}
    start: [2.78, 0.11, -0.99]
    goal: [-5.16, 1.01, -0.29]
  - name: arm6_overhead_to_right_low
    robot: ../robots/arm6.urdf
    joints: [joint_1, joint_2, joint_3]
    fixed: {joint_4: 0.0, joint_5: 0.0, joint_6: 0.0}
    start: [4.23, 0.47, 1.85]
    goal: [4.79, 0.05, -0.81]
