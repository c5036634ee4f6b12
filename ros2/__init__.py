"""zswarm.ros2: the ROS 2 encoding layer (issue 21, part 1).

Pure functions in the formats a ROS 2 Jazzy system using rmw_zenoh speaks: ``rmw`` (key
expressions, liveliness tokens, GIDs, sample attachments) and ``messages`` (CDR messages and
RIHS01 type hashes, through rosbags, loaded on first use). No Zenoh I/O here.
"""
