"""Operator touchscreen GUI: presenter (model.py, no Qt, no rclpy) and window (widgets.py)."""
