"""Shared Zenoh plumbing: keys, codec, message types, the Service base and request/reply."""
