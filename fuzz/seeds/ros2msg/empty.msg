std_msgs/msg/Empty
# nothing
