"""kiro_hydraulic: deployment emulation of the KIRO 6-DOF hydraulic manipulator.

Layers (see README and docs/): ``model`` (arm, hydraulics, environment, plant) and ``control``
(SOED, backstepping SMC, impedance, energy tank) are pure numpy/Pinocchio and never import rclpy;
``sim`` steps them in one process; ``nodes`` wrap them as rclpy nodes; ``bag`` writes MCAP.
"""

__version__ = "0.1.0"
