"""What every dacsac ROS 2 node shares: QoS profiles (qos), stamp helpers (stamps), the declared
parameter table (params) and the resilient spin loop of every node's main() (spin).

Depends on rclpy only; uav_sim, dacsac_policy and dacsac_trainer depend on it, never the other way.
"""
