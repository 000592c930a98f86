# A rigid sphere launched into the scene; its impacts are found by collision.
# Units follow the ROS convention: [unit] in a field's comment.

# stamp: launch time; frame_id: the frame of position and velocity.
std_msgs/Header header
# Centre of the sphere at launch, in header.frame_id [m].
geometry_msgs/Point position
# Linear velocity at launch, in header.frame_id [m/s].
geometry_msgs/Vector3 velocity
# Mass of the sphere [kg].
float64 mass
# Radius of the sphere [m].
float64 radius
