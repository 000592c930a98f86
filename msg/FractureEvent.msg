# Published when an object (or a fragment) breaks.
# Units follow the ROS convention: [unit] in a field's comment.

# stamp: simulation time of the fracture; frame_id: the frame of location.
std_msgs/Header header
# Name of the object that broke.
string object
# Number of vertex splits (cracks through both shell layers) in this event (count).
uint32 splits
# Ids of the fragments created by this event (see Fragment.id).
uint32[] new_fragment_ids
# Where the fracture started, in header.frame_id [m].
geometry_msgs/Point location
# Elastic energy released by the fracture [J].
float64 energy
