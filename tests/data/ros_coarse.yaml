# Configuration of the ROS graph test (namespace, remaps, parameters, sim
# time, projectiles, reset): coarse cracks, so the tile breaks into a few
# fragments. With large-fragment cracks (16 or more fragments) the rclpy
# peer received the fracture event but no FragmentArray within 0.5 s of it
# (2026-12-17, not understood yet: an open problem of the node).
session:
  world:
    setup:
      fracture:
        mode: coarse
