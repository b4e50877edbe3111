"""The real-time Zenoh service: server, zenoh config, simulator, demo."""
