# Overlay: the paper's wireless network (Table 3) at 1 Mbps: 13 nodes with random way-point
# mobility in 174 m x 174 m, 802.11b DCF, DSR routing, Rayleigh fading, each packet at its real
# size (the paper's were 98 bytes). Both
# directions name the same parameters, so they are one network (see network_emulator.manet).
network_emulator:
  ros__parameters:
    uplink:
      channel:
        model: manet
        data_rate_mbps: 1.0
        fading: rayleigh
        scenario: mobile
        seed: 1
        payload_bytes: 0           # each message at its own size (the camera's frames too); the paper: 98
    downlink:
      channel:
        model: manet
        data_rate_mbps: 1.0
        fading: rayleigh
        scenario: mobile
        seed: 1
        payload_bytes: 0           # each message at its own size (the camera's frames too); the paper: 98
# A mobile network has outages: the experiment resumes by itself after one (see the stop policy).
velocity_controller:
  ros__parameters:
    loop:
      resume_policy: automatic
position_controller:
  ros__parameters:
    mission:
      comm_loss_abort_s: 0.0
