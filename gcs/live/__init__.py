"""Live 3D view: the robot as a Foxglove scene (pure geometry, the WebSocket edge)."""
