# Overlay: the paper's wireless network (Table 3) at 11 Mbps in the real ns-3 (pip install '.[ns3]'):
# live in the network emulator (ns-3 in real time; it takes 10-20 s to start), and in simulated
# time for the batch runner (co-simulation) and `excavator-trace record`. Same parameters as the
# manet model; seed is ns-3's run number. With machine_follows_base: true (both directions) the
# machine's node stands where the simulated base is instead of moving by itself.
network_emulator:
  ros__parameters:
    uplink:
      channel:
        model: ns3
        data_rate_mbps: 11.0
        fading: rayleigh
        scenario: mobile
        seed: 1
        payload_bytes: 0           # each message at its own size (the camera's frames too); the paper: 98
    downlink:
      channel:
        model: ns3
        data_rate_mbps: 11.0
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
