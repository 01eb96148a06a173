def up() -> None:
    """placeholder"""


def demo() -> None:
    """placeholder"""
