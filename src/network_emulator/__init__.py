"""Network emulation between the machine side and the remote side: channel models and the emulator node."""
