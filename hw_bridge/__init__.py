"""hw_bridge — the hardware side of the CAN bus: frame layout and the simulated six-drive rig."""
