"""dacsac_drone: a MAVLink bridge between the dacsac ROS 2 stack and a PX4 / ArduPilot autopilot.

Core (ROS-free): frames (FLU/ENU <-> FRD/NED), safety (hold/enable, geofence, staleness), link
(pymavlink connection, setpoint encoding). Node: mavlink_bridge.
"""
