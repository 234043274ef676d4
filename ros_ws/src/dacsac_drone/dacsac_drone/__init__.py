"""dacsac_drone: a MAVLink bridge between the dacsac ROS 2 stack and a PX4 / ArduPilot autopilot.

Core (ROS-free): frames (FLU/ENU <-> FRD/NED), safety (hold/enable, vehicle mode and arming, ramp,
geofence, staleness, stream stop), link (pymavlink connection, setpoint encoding), modes (HEARTBEAT
mode encoding). Simulated vehicle (ROS-free, real MAVLink): vehicle, autopilots, vehicle_dynamics.
Node: mavlink_bridge.
"""
