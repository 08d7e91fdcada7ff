# Figure 13 with the camera on the same radio: the base mission over the Table 3 MANET (fast
# model) at 802.11b's four data rates, with no video, a fixed camera (320 x 240, quality 70, 10 Hz:
# about 580 kbit/s) or the adaptive one, and the link's traffic classes on (strict priority,
# video last and dropping its oldest frame) or off (one FIFO); every packet at its real size.
# 4 x 3 x 2 x 30 seeds = 720 runs, about 12 minutes on 2 cores.
#   excavator-sweep config/sweeps/video-data-rates.yaml
#   excavator-sweep report reports/sweeps/video-data-rates --metric command_age_p95_ms --by video
name: video-data-rates
job: base
params_files: [../excavator.yaml]
mission: ../missions/default.yaml
set:
  network_emulator/uplink.topics: [odom, base_status, camera/image_raw/compressed, camera/camera_info]
  network_emulator/downlink.topics: [cmd_vel, estop, camera/receiver_report]
  network_emulator/channel.model: manet
  network_emulator/channel.fading: rayleigh
  network_emulator/channel.payload_bytes: 0
  # A radio that queues: ns-3's DSR (the model's default) drops a packet that comes while the last
  # one for that next hop is still on its way, whatever its class, which leaves the classes
  # nothing to order (docs/network.md); this experiment is about the classes.
  network_emulator/channel.hold_until_received: false
  velocity_controller/loop.resume_policy: automatic
  position_controller/mission.comm_loss_abort_s: 0.0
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
    range: [1, 31]
report: {metric: command_age_p95_ms, x: data_rate_mbps, by: video}
