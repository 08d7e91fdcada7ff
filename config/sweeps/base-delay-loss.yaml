# Tracking error of the base mission against the network's one-way delay and loss (netem, both
# directions, jitter 20 % of the delay), 5 seeds per cell: 6 delays x 4 loss levels x 5 seeds =
# 120 runs. Each direction draws from its own seed (downlink = uplink + 1000).
#   excavator-sweep config/sweeps/base-delay-loss.yaml
#   excavator-sweep report reports/sweeps/base-delay-loss --x delay_s --by loss_probability
name: base-delay-loss
job: base
params_files: [../excavator.yaml]
mission: ../missions/default.yaml
set:
  network_emulator/channel.model: netem
axes:
  delay_s:
    params:
      network_emulator/channel.delay_s: 0.0
      network_emulator/channel.jitter_s: {scale: 0.2}
    values: [0.0, 0.05, 0.1, 0.2, 0.3, 0.4]
  loss_probability:
    params: [network_emulator/channel.loss_probability]
    values: [0.0, 0.05, 0.1, 0.2]
  seed:
    params: {network_emulator/uplink.channel.seed: 0, network_emulator/downlink.channel.seed: 1000}
    range: [1, 6]
report: {metric: error_mean_m, x: delay_s, by: loss_probability}
