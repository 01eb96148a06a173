"""The world schema: scenes, the object catalog, trays and shelves, importable without SAPIEN."""
