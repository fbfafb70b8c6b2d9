"""Object meshes by id: where they come from, their convex pieces and their masses."""
