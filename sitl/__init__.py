"""quadlink.sitl: the paper's Eq. 1 quadcopter (plant, mixing, disturbances, sensors; pure) and
the simulator process that flies it behind PX4's simulator MAVLink interface (server, cli).
Knows nothing of controllers or the bridge."""
