"""quadlink wire formats and, later, the MAVLink router and Zenoh gateway."""
