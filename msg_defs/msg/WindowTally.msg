# How many windows a link emulator has published, per window topic: the source's own count, so
# that a recorder knows of windows it never heard (a topic it had not subscribed to yet, or one
# whose last windows it missed). Published on link_emulator/windows_published (reliable,
# transient local) about once a wall second and once more, with final = true, at the stop.
# header.stamp: sim time of the tally (the emulator's clock when it was published).

std_msgs/Header header
# The fully qualified name of the emulator node that counts (each shard publishes its own).
string node
# Wall time the emulator process started, ns since the Unix epoch: with node, one run of it (a
# restarted emulator counts from 0 again; a recorder adds up its runs).
uint64 started_unix_ns
# True in the emulator's last tally, at its stop: no window follows it.
bool final
# Fully qualified window topics (links/<id>/counts, links/<id>/clicks/<a|b>,
# links/<id>/clicks_batch/<a|b>), and for each the windows published on it so far (a batch
# message counts as its windows), a count of windows since the emulator started.
string[] topics
uint64[] windows_published
