"""rigloop HIL: the rig emulator (plant, sensors, transports, scenarios, runner)."""
