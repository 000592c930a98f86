# An impulse applied to a breakable object: the node turns it into spring
# forces at the contact and may fracture the object.
# Units follow the ROS convention: [unit] in a field's comment.

# stamp: when the impulse is applied; frame_id: the frame of point and impulse.
std_msgs/Header header
# Name of the breakable object (its link name in the scene), e.g. "glass".
string object
# Contact point, in header.frame_id [m].
geometry_msgs/Point point
# Impulse vector, in header.frame_id [N*s].
geometry_msgs/Vector3 impulse
# Time over which the impulse is spread [s]; 0 = instantaneous.
float64 duration
# Radius of the contact patch [m]; 0 = the node's default.
float64 radius
