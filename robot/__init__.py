"""Everything that touches the world: Camera/Robot protocols, geometry, hardware and the sim."""
