"""One UAV's onboard brain: perception of neighbours, the flocking law, the agent node."""
