# The demo's scripted experiment on the bundled scene (scene/urdf/shatter_demo.urdf):
#   shatter impacts scene/experiment.yaml --out impacts.mcap
# Units SI: s (simulated time), m, N*s, m/s, kg. Points and vectors in the
# world frame (the table's top is at z = 0.75 m). Points are aimed at the
# objects' centres of mass plus the demo's offsets; the node applies an impact
# at the surface point nearest to `point`.
duration: 1.0            # s
events:
  # The vase pushed off the table at 1.5 m/s: its mass (0.88 kg) times
  # 1.5 m/s, spread over 50 ms and a 3 cm patch so that it is a push, not a blow.
  - at: 0.0
    note: vase pushed off the table at 1.5 m/s
    impact: {object: vase, point: [0.35, 0.15, 0.879], impulse: [1.32, 0.0, 0.0], duration: 0.05, radius: 0.03}
  # A 25 g projectile at 10 m/s (0.25 N*s) at the glass, from its -x side.
  - at: 0.1
    note: a 25 g projectile at 10 m/s
    projectile: {position: [-0.06, 0.2, 0.8236], velocity: [10.0, 0.0, 0.0], mass: 0.025, radius: 0.01}
  # A hammer blow at the tile's centre.
  - at: 0.2
    note: a hammer blow at its centre
    impact: {object: tile, point: [-0.3, -0.15, 0.758], impulse: [0.0, 0.0, -1.5], duration: 0.0, radius: 0.0}
  # A gentle push of the box, on its +x face.
  - at: 0.3
    note: a gentle push
    impact: {object: box, point: [0.325, -0.2, 0.79], impulse: [-0.02, 0.0, 0.0], duration: 0.0, radius: 0.0}
