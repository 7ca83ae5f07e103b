"""ROS 2 / MCAP ingest: message definitions, vectorised CDR codecs, MCAP reader and writer."""
