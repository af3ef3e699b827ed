"""Pure control laws: SOED, backstepping SMC, impedance, energy tank, shaping. No rclpy."""
