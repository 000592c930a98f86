# Configuration of the rclpy (Fast DDS) tile test: at most 8 fragment
# bodies per object, so that few and small fragment and marker messages go
# out (see tests/data/ros_coarse.yaml for why that matters with an rclpy
# peer). The tile's fragments can also break the vase or the glass next to
# it; the test accepts objects drawn intact or in pieces. The exact mass
# bookkeeping (fragments plus what the budget removed) is checked by the
# session and replay tests.
session:
  world:
    rigid:
      max_fragments_per_object: 8
