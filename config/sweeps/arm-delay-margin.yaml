# The arm's delay margin with the controller at the remote side: the dig cycle (cutting through
# the default soil, unknown 500 kg payload) over netem links of growing one-way delay (jitter 40 %
# of the delay, 2 % loss each way), CTC against the robust law with boundary layer, 5 seeds per
# cell: 2 laws x 6 delays x 5 seeds = 60 runs.
#   excavator-sweep config/sweeps/arm-delay-margin.yaml
#   excavator-sweep report reports/sweeps/arm-delay-margin --metric o3_mean_m --metric o3_max_m
name: arm-delay-margin
job: arm
params_files: [../excavator.yaml]
set:
  excavator_plant/arm.payload_kg: 500.0
  excavator_plant/soil.enabled: true
  arm_controller/placement: remote
  arm_controller/rc.bound_form: paper
  arm_controller/rc.boundary_layer: 1.0
  network_emulator/uplink.topics: [joint_states, arm_status]
  network_emulator/downlink.topics: [arm_torque_cmd, arm_goal]
  network_emulator/channel.model: netem
  network_emulator/channel.loss_probability: 0.02
axes:
  controller:
    params: [arm_controller/controller]
    values: [ctc, rc]
  delay_s:
    params:
      network_emulator/channel.delay_s: 0.0
      network_emulator/channel.jitter_s: {scale: 0.4}
    values: [0.0, 0.002, 0.004, 0.006, 0.008, 0.01]
  seed:
    params: {network_emulator/uplink.channel.seed: 0, network_emulator/downlink.channel.seed: 1000}
    range: [1, 6]
report: {metric: o3_mean_m, x: delay_s, by: controller}
