# An example arm goal: raise the bucket, then reach out (joint angles in rad, times from the start).
arm_goal:
  key_poses:
    - {time_s: 3.0, q: [0.7, -1.6, -0.6]}
    - {time_s: 6.0, q: [0.4, -1.1, -0.8]}
