# Cassie, both legs, from example-robot-data's cassie_v2.sdf (read in place, never copied),
# loaded by parallel_dyn.importers.sdf (docs/robot-library.md, "Cassie").
#
# Modelling choices:
# - the pelvis (the SDF's root link) is fixed to the world: legs in the air, as on a test stand;
# - the leaf springs (joints with a spring_stiffness: knee-shin and tarsus/heel) are locked
#   at their reference: the standard rigid Cassie model (lock_springs);
# - the achilles rod's heel-end joint is read as a ball joint, as on the robot and in
#   Agility's MuJoCo model: the SDF's revolute there is tilted 4.5 degrees out of the leg
#   plane, so with rigid springs the revolute-spherical rod would lock the knee, and freeing
#   the heel spring instead would make it turn 0.066 rad for 0.05 rad of knee motion. With a
#   ball at each end the rod's idle spin is removed like any other (a universal joint);
# - the actuated joints are the ten motor outputs *-op (hip roll, yaw, pitch, knee, foot of
#   each leg); the task (no end_effector here) is chosen: both feet, 5 coordinates each.
name: cassie
description: Agility Robotics Cassie, both legs, pelvis fixed, leaf springs locked (cassie_v2.sdf)
source: example-robot-data cassie_v2.sdf (DAIRLab cassie-gazebo-sim)
license: ISC (Agility Robotics)
sdf:
  package: example-robot-data
  path: robots/cassie_description/robots/cassie_v2.sdf
  install: pip install example-robot-data
actuation:
  motors: [left-roll-op, left-yaw-op, left-pitch-op, left-knee-op, left-foot-op,
           right-roll-op, right-yaw-op, right-pitch-op, right-knee-op, right-foot-op]
ball_joints: [left-achilles-spring-joint, right-achilles-spring-joint]
lock_springs: true
gravity: [0.0, 0.0, -9.81]
