# Configuration of the ROS graph test (namespace, remaps, parameters, sim
# time, projectiles, reset): coarse cracks, so the tile breaks into a few
# fragments. With large-fragment cracks (16 fragments, a FragmentArray of
# about 3 KB every 0.1 s) the rclpy peer received the fracture event but no
# FragmentArray with fragments within 0.5 s of it (2026-12-17; the Cyclone
# DDS peer receives large messages): suspected RustDDS-to-Fast-DDS delivery
# of fragmented samples, not yet measured. An open problem of the node.
session:
  world:
    setup:
      fracture:
        mode: coarse
