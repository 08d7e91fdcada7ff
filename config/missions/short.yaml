# A short mission (about 3 m, 15 s) for quick checks and integration tests.
mission:
  name: short-dogleg
  waypoints:
    - [1.5, 0.0]
    - [2.5, 1.0]
