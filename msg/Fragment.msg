# One rigid fragment of a broken object (an element of FragmentArray).
# Units follow the ROS convention: [unit] in a field's comment.

# Name of the object this fragment came from.
string object
# Fragment id, unique within the object (no unit).
uint32 id
# TF frame of the fragment's body (origin at its centre of mass), e.g. "glass/fragment_3".
string frame_id
# Pose of the body frame in the enclosing header's frame: position in m, orientation a unit quaternion.
geometry_msgs/Pose pose
# Velocity of the centre of mass in the enclosing header's frame: linear in m/s, angular in rad/s.
geometry_msgs/Twist twist
# Mass of the fragment [kg].
float64 mass
# Half extents of the fragment's bounding box in the body frame [m].
geometry_msgs/Vector3 half_extents
# Number of triangles of the fragment's closed surface (count).
uint32 triangle_count
# When the fragment was created (ROS time: sec and nanosec).
builtin_interfaces/Time created
