"""Wiring the stages to sources and walls: the pipeline, the live loop and its threads,
queues and telemetry, the on-site calibration, recordings and the config file."""
