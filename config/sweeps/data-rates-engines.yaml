# Figure 13 on both network engines side by side: the fast model and the real ns-3, co-simulated
# packet by packet (pip install '.[ns3]'; an ns-3 run takes 10-20 s, so 640 runs take about
# 90 minutes on 2 cores). Same settings as data-rates.yaml, 80 seeds per rate and engine (a run
# of the mobile network may lose its route for good, and whether a seed meets such an outage
# decides most of its figures: ten seeds do not settle them, and forty left the engines'
# odometry loss intervals wide). The fast model's nodes replay ns-3's movements of the same seed
# (tests/data/ns3-movements, recorded to 620 s), so each seed is one geometry on both engines.
#   excavator-sweep config/sweeps/data-rates-engines.yaml
#   excavator-sweep report reports/sweeps/data-rates-engines --metric error_mean_m --metric odom_loss_pct
name: data-rates-engines
job: base
params_files: [../excavator.yaml]
mission: ../missions/default.yaml
set:
  network_emulator/uplink.topics: [odom]
  network_emulator/downlink.topics: [cmd_vel]
  network_emulator/channel.fading: rayleigh
  velocity_controller/loop.resume_policy: automatic
  position_controller/mission.comm_loss_abort_s: 0.0
axes:
  engine:                 # the fast model on ns-3's own node movements of each seed: one geometry
    values:
      manet: {network_emulator/channel.model: manet,
              network_emulator/channel.movements_file: "tests/data/ns3-movements/fading-rayleigh_scenario-mobile_s{seed}.json"}
      ns3: {network_emulator/channel.model: ns3}
  data_rate_mbps:
    params: [network_emulator/channel.data_rate_mbps]
    values: [1.0, 2.0, 5.5, 11.0]
  seed:
    params: [network_emulator/channel.seed]
    range: [1, 81]
report: {metric: error_mean_m, x: data_rate_mbps, by: engine}
