# NS/ibvs/tag: the detector's verdict on one image, the corners in pixels (u1 v1 ... u4 v4).
std_msgs/Header header
bool visible
int32 id
float64[] corners
