"""What a reader sees: figures, Rerun recordings, videos and the report."""
