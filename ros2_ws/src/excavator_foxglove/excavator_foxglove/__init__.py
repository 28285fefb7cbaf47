"""The graph live in Foxglove (see bridge_node)."""
