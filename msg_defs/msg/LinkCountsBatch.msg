# The count-mode coincidence tables of many links over one processing step of a link emulator
# (link_emulator.data_plane: batched, on batches/counts or batches/counts/shard<k>of<N>): one
# topic per emulator shard, however many links. For each link with windows in the step, one
# CoincidenceCountsBatch of its consecutive windows (a gap in the schedule, a test period's
# idle windows, starts another), links in the plan's order, each link's windows in order.
# header.stamp: sim time at which the last window of the step was closed.

std_msgs/Header header
CoincidenceCountsBatch[] batches
