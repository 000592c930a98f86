# The demo's scripted experiment on the bundled scene (scene/urdf/shatter_demo.urdf):
#   shatter impacts scene/experiment.yaml --out impacts.mcap
# Units SI: s (simulated time), m, N*s, m/s, kg. Points and vectors in the
# world frame (the table's top is at z = 0.75 m). Points are aimed at the
# objects' centres of mass plus the demo's offsets; the node applies an impact
# at the surface point nearest to `point`.
duration: 1.2            # s
events:
  # A steel ball (25 mm radius, 7850 kg/m^3: 0.514 kg) set rolling along the
  # table at 2.5 m/s from 0.25 m in front of the vase: it knocks the vase
  # (0.88 kg) towards the table's +x edge, 0.25 m away.
  - at: 0.0
    note: a steel ball rolling into the vase at 2.5 m/s
    projectile: {position: [0.1, 0.15, 0.775], velocity: [2.5, 0.0, 0.0], mass: 0.514, radius: 0.025}
  # A 20 g projectile at 40 m/s (0.8 N*s) through the glass, from its +x
  # side (the glass flies off towards -x, away from the vase).
  - at: 0.1
    note: a 20 g projectile at 40 m/s
    projectile: {position: [0.08, 0.2, 0.8236], velocity: [-40.0, 0.0, 0.0], mass: 0.02, radius: 0.008}
  # A hammer blow at the tile's centre: 3 N*s through a 16 mm face in 1 ms.
  - at: 0.2
    note: a hammer blow at its centre
    impact: {object: tile, point: [-0.3, -0.15, 0.758], impulse: [0.0, 0.0, -3.0], duration: 0.001, radius: 0.008}
  # A gentle push of the box on its +x face: 0.02 N*s over 10 ms through a
  # 3 cm fingertip-sized patch (2 N).
  - at: 0.3
    note: a gentle push
    impact: {object: box, point: [0.325, -0.2, 0.79], impulse: [-0.02, 0.0, 0.0], duration: 0.01, radius: 0.03}
