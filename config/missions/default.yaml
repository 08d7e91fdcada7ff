# The default demo mission: a loop of about 13 m around a 4 m x 3 m site, back near the start.
mission:
  name: site-loop
  waypoints:
    - [3.0, 0.0]
    - [4.0, 1.5]
    - [3.0, 3.0]
    - [0.0, 3.0]
    - [-1.0, 1.5]
    - [0.0, 0.2]
