"""Recording runs as rosbag2-compatible MCAP bags: writer, schemas, metadata; recovery of a
cut bag in :mod:`.recover` (``python -m antislip_ros.recording.recover BAG``)."""
from .bag_writer import BagWriter, RecordingError, prepare_bag_dir
from .metadata import decode_run_info, load_run_info_file, run_info

__all__ = ["BagWriter", "RecordingError", "prepare_bag_dir", "run_info",
           "decode_run_info", "load_run_info_file"]
