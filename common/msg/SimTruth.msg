# NS/sim/truth: the sim's ground truth at one tick (pose x y yaw, camera x y z yaw, v omega).
std_msgs/Header header
float64[] pose
float64 head_pan
float64[] camera
float64[] velocity
string[] contacts
float64 clearance_m
int64 deadline_misses
