# Time-tagged detector clicks of one end of one link over one window, as a time tagger emits them.
# header.stamp: sim time at which the window was closed; header.frame_id: the end's id.

std_msgs/Header header
string link_id
# Which end: "a" or "b".
string end

# Window covered, both in nanoseconds of sim time since the Unix epoch: [start, end).
int64 window_start_ns
int64 window_end_ns
# Increments by one per window per (link, end); a gap means a lost window.
uint64 sequence

# Click time tags, picoseconds since window_start_ns, sorted ascending, each >= 0.
int64[] time_tags_ps
# Index into this end's setting list for each click (same length as time_tags_ps).
uint8[] setting_index
# Measurement outcome of each click, +1 or -1 (same length as time_tags_ps).
int8[] outcome
