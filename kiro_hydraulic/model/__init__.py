"""Pure models: arm rigid-body dynamics, hydraulic actuators, environment, plant. No rclpy."""
