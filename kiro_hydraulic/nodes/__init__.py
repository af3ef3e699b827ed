"""Thin rclpy node wrappers."""
