"""The recording: the tick-record format and metadata, the writer (off the hot path) and
its readers."""
