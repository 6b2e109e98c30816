"""Run logs: the MCAP record layout, the recorder and the reader."""
