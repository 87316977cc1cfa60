"""A small pure-numpy DEM: the reference engine granbench cross-checks LIGGGHTS and YADE against.

Modules, one job each:
  particles   particle state (3D spheres or 2D disks), masses and inertias
  contacts    contact laws (Hooke, Hertz-Mindlin as LIGGGHTS writes them, epsd2 rolling;
              optional friction per contact, for pairs of particle kinds)
  vec         component-major vector helpers shared by 2D and 3D
  neighbours  cell-list neighbour search with a skin, periodic axes, history transfer
  walls       plane walls with their own material
  fused2d     2D pairs and walls in one batch (the same law; fewer numpy passes)
  fused3d     3D pairs and walls in one batch, rolling included, with a near list
  rigid       rigid bodies made of several spheres
  integrate   velocity Verlet (the scheme of LIGGGHTS nve/sphere)
  simulation  the time loop, stability checks and frame recording
  timestep    Rayleigh / contact-time critical step and the refusal of a too-large dt
  tiny        the same contact law on Python floats, for systems of a few particles
  cases       the verification cases impact, incline, gas, column from a contract context
  scenes      the scenes bed and tilt (grains table, lateral periodic/walls, early stops)
  slider      the scene slider: a rigid plate created on the relaxed, tilted bed
  point_load  the 2D scene point-load: disks poured, tilted, pushed by a growing force
  inputs      the input tables written by the adapter (grains, slider plate)
  output      frames -> the contract's particle table; the scenes' grains/series tables

Arrays are component-major, shape (dim, N): x[0] is contiguous, which keeps the per-contact
gathers and scatter-adds fast. In 2D the angular velocity has one component (z).
"""
