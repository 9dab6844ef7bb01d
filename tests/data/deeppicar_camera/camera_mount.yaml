# Nominal mount of the DeepPiCar camera (about 12 cm high, tilted down), for the replay test only.
x: 0.12
y: 0.0
z: 0.12
roll: 0.0
pitch: 0.45
yaw: 0.0
