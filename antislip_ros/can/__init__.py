"""The CAN side of ``can_bridge``: the shipped DBC (``antislip.dbc``) and its frames.

:mod:`.frames` encodes and decodes the frames with cantools. It needs the ``can`` extra
(``pip install 'antislip_ros[can]'``: cantools, and python-can for the bus in the node); nothing
else of the package imports it.
"""
from pathlib import Path

DBC_FILE = Path(__file__).resolve().with_name("antislip.dbc")
"""The frames between the bridge and a wheel-slide protection unit (doc/guide/can.md)."""
