# The arm's delay margin over the radio, on both network engines: the dig cycle of
# arm-delay-margin.yaml (soil, unknown 500 kg payload, the controller at the remote side), its
# joint states up and torques down over the mobile MANET with Rayleigh fading, the fast model
# against the real ns-3 co-simulated packet by packet (pip install '.[ns3]'; the fast model's nodes
# replay ns-3's movements of the same seed), CTC against the
# robust law, at 1 and 11 Mbps, 10 seeds: 2 laws x 2 engines x 2 rates x 10 seeds = 80 runs.
#   excavator-sweep config/sweeps/arm-manet-engines.yaml
#   excavator-sweep report reports/sweeps/arm-manet-engines --metric o3_mean_m --metric o3_max_m
name: arm-manet-engines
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
  network_emulator/channel.fading: rayleigh
axes:
  law_engine:
    values:
      ctc-manet: {network_emulator/channel.model: manet, arm_controller/controller: ctc,
                  network_emulator/channel.movements_file: "tests/data/ns3-movements/fading-rayleigh_scenario-mobile_s{seed}.json"}
      ctc-ns3: {network_emulator/channel.model: ns3, arm_controller/controller: ctc}
      rc-manet: {network_emulator/channel.model: manet, arm_controller/controller: rc,
                 network_emulator/channel.movements_file: "tests/data/ns3-movements/fading-rayleigh_scenario-mobile_s{seed}.json"}
      rc-ns3: {network_emulator/channel.model: ns3, arm_controller/controller: rc}
  data_rate_mbps:
    params: [network_emulator/channel.data_rate_mbps]
    values: [1.0, 11.0]
  seed:
    params: [network_emulator/channel.seed]
    range: [1, 11]
report: {metric: o3_mean_m, x: data_rate_mbps, by: law_engine}
