# All fragments alive at one instant.

# stamp: simulation time of the state; frame_id: the frame of poses and twists.
std_msgs/Header header
# The fragments, in no particular order.
Fragment[] fragments
