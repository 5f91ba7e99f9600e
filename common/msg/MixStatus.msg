# NS/mix/status: what the mixer decided at one tick (docs/record.md).
std_msgs/Header header
int32 state
string criterion
string controller
bool arrived
bool target_lost
float64 d_os
float64 corner_error_px
bool guard
int64 scan_stamp_ns
int64 image_stamp_ns
