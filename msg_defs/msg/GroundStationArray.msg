# The live registry of ground stations. Published transient-local: late joiners get the latest.
# header.stamp: sim time of the last change; header.frame_id: "earth".
std_msgs/Header header
GroundStation[] stations
