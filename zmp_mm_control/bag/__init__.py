"""rosbag2 MCAP bags: recorder writer, reader (tolerates truncation), player."""
