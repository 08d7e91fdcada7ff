# The video sweep (video-data-rates.yaml) on the real ns-3, co-simulated packet by packet (pip
# install '.[ns3]'): with classes on, a QoS ad hoc MAC (802.11e EDCA) puts each packet in its
# class's access category at the two end nodes (ns-3's DSR forwards everything as best effort);
# off, the paper's DCF and one FIFO. 4 x 3 x 2 x 5 seeds = 120 runs of 10-30 s each: about
# 25 minutes on 2 cores.
#   excavator-sweep config/sweeps/video-data-rates-ns3.yaml
name: video-data-rates-ns3
job: base
params_files: [../excavator.yaml]
mission: ../missions/default.yaml
set:
  network_emulator/uplink.topics: [odom, base_status, camera/image_raw/compressed, camera/camera_info]
  network_emulator/downlink.topics: [cmd_vel, estop, camera/receiver_report]
  network_emulator/channel.model: ns3
  network_emulator/channel.fading: rayleigh
  network_emulator/channel.payload_bytes: 0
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
      "off": {network_emulator/uplink.scheduling: fifo, network_emulator/downlink.scheduling: fifo,
              network_emulator/channel.access_categories: false}
      "on": {network_emulator/uplink.scheduling: priority, network_emulator/downlink.scheduling: priority,
             network_emulator/channel.access_categories: true}
  seed:
    params: [network_emulator/channel.seed]
    range: [1, 6]
report: {metric: command_age_p95_ms, x: data_rate_mbps, by: video}
