"""quadlink.bridge: the MAVLink router between the vehicle and ground stations, the Zenoh
gateway, and the monitors and recorder on the Zenoh side. Knows only what the wire carries."""
