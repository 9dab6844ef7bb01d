"""MiniCity experiments: batch SIL city, data generation, deployment/safety/driving evaluations, the minicity CLI, the ROS session harness."""
