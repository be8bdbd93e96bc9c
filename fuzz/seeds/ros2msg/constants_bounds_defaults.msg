fleet_msgs/msg/Beacon
# a comment line
int32 X=3            # constant
string NAME="a # b"  # the value keeps the quoted hash
float64 w 1          # default
string<=10 label
int32[<=5] small
uint8[] data
float64[36] covariance
Header header
time stamp
geometry_msgs/Point[] points
Battery battery
================================================================================
MSG: fleet_msgs/Battery
float32 volts
uint8 STATE_OK=0
bool[3] cells
