# The paper's Figure 13 with confidence intervals: the base mission over the Table 3 MANET (13 mobile
# nodes, DSR, Rayleigh fading; one network carries both directions) at 802.11b's four data rates,
# 30 network seeds per rate (120 runs, about a minute on 2 cores). As excavator-data-rates: only
# the state and control flows cross the network, and the mission rides through outages.
#   excavator-sweep config/sweeps/data-rates.yaml && excavator-sweep report reports/sweeps/data-rates
name: data-rates
job: base
params_files: [../excavator.yaml]
mission: ../missions/default.yaml
set:
  network_emulator/uplink.topics: [odom]
  network_emulator/downlink.topics: [cmd_vel]
  network_emulator/channel.model: manet
  network_emulator/channel.fading: rayleigh
  velocity_controller/loop.resume_policy: automatic
  position_controller/mission.comm_loss_abort_s: 0.0
axes:
  data_rate_mbps:
    params: [network_emulator/channel.data_rate_mbps]
    values: [1.0, 2.0, 5.5, 11.0]
  seed:
    params: [network_emulator/channel.seed]
    range: [1, 31]
report: {metric: error_mean_m, x: data_rate_mbps}
