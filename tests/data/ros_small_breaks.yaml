# Configuration of the rclpy (Fast DDS) tile test: at most 8 fragment
# bodies per object, so that few and small marker messages go out (Fast
# DDS readers with default buffers take seconds for messages above about
# 1.4 MB, and the late transient-local subscriber of this test gets them
# all again). The tile's fragments can also break the vase or the glass next to
# it; the test accepts objects drawn intact or in pieces. The exact mass
# bookkeeping (fragments plus what the budget removed) is checked by the
# session and replay tests.
session:
  world:
    rigid:
      max_fragments_per_object: 8
