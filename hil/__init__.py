"""Real-time HIL controller for the Ahmed & Rios (2018) Van der Pol board."""
