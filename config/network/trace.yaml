# Overlay: replay a recorded per-packet trace (the reference simulator's CSV format, plain or
# gzip-compressed, or one written by `excavator-trace record`): here one of ns-3's reference runs,
# fixed 30 m with Rayleigh fading at 11 Mbps. Paths are relative to the directory the nodes start
# in (these work from the repository's root); an absolute path is safest.
network_emulator:
  ros__parameters:
    uplink:
      channel:
        model: trace
        trace_file: tests/data/ns3-traces/fixed30_ray_n3_arpstatic_r11_s1.csv.gz
        flow: state          # uplink packets replay the state flow
        loop: true           # start again at the end of the trace
    downlink:
      channel:
        model: trace
        trace_file: tests/data/ns3-traces/fixed30_ray_n3_arpstatic_r11_s1.csv.gz
        flow: control        # downlink packets replay the control flow
        loop: true
