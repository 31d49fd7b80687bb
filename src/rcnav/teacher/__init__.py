"""The teacher: the supervisor that demonstrates the routes, and its recordings."""
