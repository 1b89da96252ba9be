# All satellites of the constellation at one instant.
# header.stamp: the sim time of the states; header.frame_id: "earth" (ECEF, REP-105).
std_msgs/Header header
SatelliteState[] satellites
