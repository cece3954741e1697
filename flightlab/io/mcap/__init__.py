"""MCAP: streaming record scan, numpy CDR decode, user channel mappings and the ROS 2 writer."""
