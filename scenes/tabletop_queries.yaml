# Queries for tabletop.scene (MoveIt .scene files cannot hold queries): this file includes the
# obstacles of tabletop.scene and adds the queries, so `--scene tabletop_queries.yaml --query ...`
# plans among the MoveIt scene's obstacles.
include: tabletop.scene
queries:
  - name: bottle_gap_to_ball
    robot: ../robots/paper_arm.urdf
    start: [-0.19, 0.53, -1.73]        # tip between the bottle and the cereal box
    goal: [0.34, 0.37, -0.99]          # tip beside the ball
  - name: ball_to_table_corner
    robot: ../robots/paper_arm.urdf
    start: [0.34, 0.37, -0.99]
    goal: [-1.05, 0.47, -1.53]         # tip over the table's near corner
  - name: under_lamp_to_table_corner
    robot: ../robots/paper_arm.urdf
    start: [0.22, 1.23, -1.18]         # tip beside the pendant lamp
    goal: [-1.05, 0.47, -1.53]
