"""Software-in-the-loop MiniCity: HD map, vehicle model, motion capture, camera, batch simulation."""
