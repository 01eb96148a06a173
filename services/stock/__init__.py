"""The store's stock task: shelf layouts (static display planning) and, later, stocking."""
