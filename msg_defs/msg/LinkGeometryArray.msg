# Every satellite-station link (and satellite-satellite link when enabled) at one instant.
# header.stamp: sim time; header.frame_id: "earth".
std_msgs/Header header
LinkGeometry[] links
