"""The world: desert terrain, quadrotor rigid bodies in PyBullet, the emulated flight stack,
metrics, and the world node that paces the swarm."""
