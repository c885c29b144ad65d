"""The live 3D view: the robot's shapes from the nominal model (robot_shapes, ROS-free) and the
Foxglove scene built from them (foxglove_scene); nodes/viewer.py serves it."""


def view_url(port: int = 8765, host: str = 'localhost') -> str:
    """What to open in the Foxglove app (Open connection -> Foxglove WebSocket)."""
    return f'ws://{host}:{port}'
