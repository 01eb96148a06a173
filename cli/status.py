def status() -> None:
    """placeholder"""
