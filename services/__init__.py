"""The vehicle service: perception, FDII, control, the Zenoh node and the CLI."""
