"""The MCAP log: recorder, reader, recovery, decoding, replay audit."""
