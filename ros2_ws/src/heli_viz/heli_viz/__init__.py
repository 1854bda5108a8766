"""Live visualisation of the heli stack: the Foxglove WebSocket server heli_foxglove and its layout."""
