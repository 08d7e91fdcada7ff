# Overlay: replay a recorded per-packet trace (the reference simulator's CSV format, or one written
# by `excavator-trace record`). Paths are relative to the directory the nodes start in; the
# launch scripts run from wherever you call them, so an absolute path is safest.
network_emulator:
  ros__parameters:
    uplink:
      channel:
        model: trace
        trace_file: ../shared/reference/ns3-traces/fixed30_ray_n3_arpstatic_r11_s1.csv
        flow: state          # uplink packets replay the state flow
        loop: true           # start again at the end of the trace
    downlink:
      channel:
        model: trace
        trace_file: ../shared/reference/ns3-traces/fixed30_ray_n3_arpstatic_r11_s1.csv
        flow: control        # downlink packets replay the control flow
        loop: true
