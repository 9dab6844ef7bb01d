"""Shared foundation of the MiniCity stack: HD map, geometry, parameter loading, the ROS adapter."""
