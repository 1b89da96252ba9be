# Every link's latest Bell test.
std_msgs/Header header
BellTest[] tests
