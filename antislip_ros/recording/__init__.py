"""Recording runs as rosbag2-compatible MCAP bags (writer, schemas, metadata, recovery)."""
from .bag_writer import BagWriter, RecordingError, prepare_bag_dir
from .metadata import decode_run_info, load_run_info_file, run_info, write_run_info_file
from .recover import recover

__all__ = ["BagWriter", "RecordingError", "prepare_bag_dir", "recover", "run_info",
           "decode_run_info", "load_run_info_file", "write_run_info_file"]
