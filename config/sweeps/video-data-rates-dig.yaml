# The dig cycle with the camera on the same radio (see video-data-rates.yaml): the arm controller
# at the machine (the default), the joint states (100 Hz) and the arm's status crossing to the
# operator as in the live stack, the camera's frames with them. 4 x 3 x 2 x 10 seeds = 240 runs.
#   excavator-sweep config/sweeps/video-data-rates-dig.yaml
name: video-data-rates-dig
job: arm
params_files: [../excavator.yaml]
set:
  network_emulator/uplink.topics: [joint_states, arm_status, camera/image_raw/compressed, camera/camera_info]
  network_emulator/downlink.topics: [arm_goal, estop, camera/receiver_report]
  arm_controller/placement: machine
  network_emulator/channel.model: manet
  network_emulator/channel.fading: rayleigh
  network_emulator/channel.payload_bytes: 0
  # A radio that queues: ns-3's DSR (the model's default) drops a packet that comes while the last
  # one for that next hop is still on its way, whatever its class, which leaves the classes
  # nothing to order (docs/network.md); this experiment is about the classes.
  network_emulator/channel.hold_until_received: false
axes:
  data_rate_mbps:
    params: [network_emulator/channel.data_rate_mbps]
    values: [1.0, 2.0, 5.5, 11.0]
  video:
    values:
      "off": {camera/camera.enabled: false}
      fixed: {camera/adaptation.enabled: false}
      adaptive: {camera/adaptation.enabled: true}
  classes:
    values:
      "off": {network_emulator/uplink.scheduling: fifo, network_emulator/downlink.scheduling: fifo}
      "on": {network_emulator/uplink.scheduling: priority, network_emulator/downlink.scheduling: priority}
  seed:
    params: [network_emulator/channel.seed]
    range: [1, 11]
report: {metric: frame_latency_p95_ms, x: data_rate_mbps, by: video}
