"""Files in and out: the one atomic writer and strict JSON encoder, output claims, run folders, signals."""
