"""The simulated world: source, vehicles, sensors at topic level, the acoustic channel."""
