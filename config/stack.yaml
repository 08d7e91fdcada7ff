# Overlay for a full stack started by scripts/demo: the machine starts sampling once both of
# its pose consumers (the network emulator and the recorder) have connected, so that the bag
# holds every sample the emulator forwards from the first one on.
excavator_plant:
  ros__parameters:
    plant:
      wait_for_subscribers: 2
