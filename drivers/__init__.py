"""Device drivers behind one protocol (drivers.base.Device)."""
