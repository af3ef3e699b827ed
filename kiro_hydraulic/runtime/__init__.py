"""ROS-free supervisors: what a graph node does around its law (gaps, restarts, sensor checks), written once so
that the node (an adapter over rclpy) and the in-process engine run the same policy. No rclpy, no file format."""
