"""Everything that touches the world: Camera/Robot protocols, geometry, hardware, rigs and the sim."""
