"""The environment: worlds, geometry, the robot, the batched simulator."""
