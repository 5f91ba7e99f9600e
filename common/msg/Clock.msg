# NS/clock: one lockstep tick (docs/design.md#lockstep). The first field is rosgraph_msgs/Clock's.
builtin_interfaces/Time clock
int64 tick
int64 period_ns
bool scan
bool image
bool depth
int32 image_latency
int32 scan_latency
