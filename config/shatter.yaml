# shatter's configuration. This file is the built-in default: a `--config FILE`
# with any subset of these keys overrides them. Units are SI (m, kg, s).

# Material of a bare mesh given as a scene, and of breakable links that name none.
default_material: porcelain

# Extra or overriding materials, same layout as config/materials.yaml (path
# relative to this file). null: only the built-in table.
materials_file: null

# Pose of the whole robot/scene in the world frame: xyz in m, rpy in rad.
world_pose:
  xyz: [0.0, 0.0, 0.0]
  rpy: [0.0, 0.0, 0.0]

# package:// resolution, after AMENT_PREFIX_PATH and ROS_PACKAGE_PATH:
# package name -> directory (relative paths are relative to this file).
packages: {}

# Skip links whose meshes cannot be resolved or read (a warning each) instead
# of failing.
skip_missing: false

# Breakable links by name or glob pattern; the first matching pattern wins.
# material: a name from the materials table; thickness: shell thickness in m
# (omitted: the material's default_thickness). Links matched by no pattern,
# and with no <shatter .../> tag in the URDF, are static scenery.
links: {}
#  vase_link: { material: porcelain, thickness: 0.004 }
#  "glass_*": { material: soda_lime_glass }

# Mesh cleaning.
mesh:
  # Weld vertices closer than this fraction of the bounding-box diagonal.
  weld_tolerance: 1.0e-7
  # Drop triangles with area below this fraction of diagonal^2.
  degenerate_area: 1.0e-14
  # Split edges longer than this (m) before fracture; null: never.
  max_edge_length: null
  # Search exact self-intersections for the report (BVH, exact predicates).
  find_self_intersections: true

# Tessellation of URDF primitives (box, cylinder, sphere, capsule).
tessellation:
  # Segments around cylinders and capsules.
  segments: 32
  # Icosphere subdivision level for spheres (20 * 4^n triangles).
  sphere_subdivisions: 3
  # Longest edge on boxes and cylinder sides, m; null: coarsest.
  max_edge: null

# On-disk cache of thick shells: a scene's second run does no shell work.
cache:
  # false: build every shell every time (as `--no-cache`).
  enabled: true
  # Cache directory (relative to this file); null: $XDG_CACHE_HOME/shatter,
  # else $HOME/.cache/shatter. $SHATTER_CACHE_DIR overrides both.
  dir: null
