"""quadlink simulator side: the paper's Eq. 1 quadcopter, its disturbances and integrator."""
