"""The Zenoh router that `stowbot up` starts: every service and CLI tool connects to it."""
