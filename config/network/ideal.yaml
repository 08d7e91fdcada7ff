# Overlay: a perfect network (pass-through in both directions).
network_emulator:
  ros__parameters:
    uplink:
      channel:
        model: ideal
    downlink:
      channel:
        model: ideal
