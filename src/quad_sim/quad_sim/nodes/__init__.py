"""The ROS 2 nodes of ``quad_sim``: the simulator (``quad_sim_node``), the
scenario player, the MCAP recorder (``bag_record``) and replay (``bag_replay``)."""
