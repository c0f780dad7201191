"""What a run looks like: rerun recordings (.rrd), still snapshots and MP4 video."""
