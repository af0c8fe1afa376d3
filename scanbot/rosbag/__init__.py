"""ROS 2 bags and MCAP files in and out: a scan exported as the bag a real cell records, and a recorded bag read as a scan."""
