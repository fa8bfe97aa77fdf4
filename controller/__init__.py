"""quadlink.controller: the paper's hybrid laws, references, allocation, modes and missions
(pure), and the controller process: the HIL link to the simulator and the MAVLink vehicle
ground stations see (hil, vehicle, mission_link, cli)."""
