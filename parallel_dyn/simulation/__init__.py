"""Forward simulation of a closed-loop robot under actuator torques, in two engines.

One concept per module: ``torques`` (the input), ``results`` (what both engines
record), ``engine`` (ours; ``compiled_loop`` its loop in C++), ``mjcf_export`` with ``mjcf_closures`` (the robot written
as MJCF), ``mujoco_engine`` (MuJoCo on that model), ``simulate`` (one entry point for
both). May import the model, the kinematics and the foundation modules; MuJoCo only
inside the functions that step or compile it.
"""
