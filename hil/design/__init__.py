"""The design module: plant files, GRKM, DPF placement, PI locus and the loop predictions."""
