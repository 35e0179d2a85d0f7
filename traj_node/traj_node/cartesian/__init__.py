"""
Cartesian trajectories with inverse kinematics in the loop (pure: numpy/scipy only).

- :mod:`.poses` homogeneous transforms, quaternions (x, y, z, w), single-axis interpolation
- :mod:`.paths` line, circle and blended sequences on one path parameter
- :mod:`.timelaw` the 1-D time law on the path parameter (core methods)
- :mod:`.speed_profile` the ``velocity_profile`` law: limits varying along s, forward/backward pass
- :mod:`.robot_model` a URDF parsed once: joints, joint limits, chains (and collision geometry)
- :mod:`.chain` kinematic chains from URDF or DH: FK and geometric Jacobian
- :mod:`.kernel` FK + Jacobian of one configuration in plain floats (the IK loop's hot path)
- :mod:`.ik` damped-least-squares IK and the analytic planar 2R IK
- :mod:`.ik_loop` the path sampled at the control period, IK per sample, failure checks
- :mod:`.goal` :func:`plan_cartesian_goal` / :func:`plan_cartesian_path`, the entry points
"""
